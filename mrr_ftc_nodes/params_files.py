"""ROS params files on a node's command line, checked before rcl reads them.

rcl parses every ``--params-file`` inside ``rclpy.init`` and reports a file it cannot read as
an ``RCLError`` traceback (``Cannot have a value before ros__parameters`` for a scenario file
given by mistake). :func:`prepare` runs first, in the node's ``main()``:

* a ``--params-file`` that is not a file but a name is looked up under the package's
  ``config/params/`` (``--params-file paper_sec5`` -> ``config/params/paper_sec5.yaml``, as the
  ``mrr`` command does), and replaced by that path;
* each file must be YAML whose top level maps node names to ``{ros__parameters: {...}}``;
  anything else is a :class:`~mrr_ftc_nodes.core.schema.ConfigError` naming the file and the
  key.

Once the node exists, :func:`check_sections` refuses files none of whose sections applies to
it (``mrr module m9`` with a file for m1..m3 would otherwise run m9 on defaults). Section keys
match as rcl matches them: a fully qualified node name, ``*`` for one name token and ``**`` for
any number of them (``/**`` is every node).
"""
from __future__ import annotations

import re
from collections.abc import Iterable, Sequence
from pathlib import Path

from mrr_ftc_nodes import yaml_files
from mrr_ftc_nodes.core.schema import ConfigError
from mrr_ftc_nodes.share import find_config

ROS_ARGS, END_ROS_ARGS, PARAMS_FILE = "--ros-args", "--", "--params-file"
PARAMETERS_KEY = "ros__parameters"


def prepare(argv: Sequence[str]) -> tuple[list[str], list[Path]]:
    """``argv`` with each params-file name replaced by its path, and the files; ConfigError
    for a file that is missing or not a ROS params file."""
    out, files = list(argv), []
    inside = False
    for i, arg in enumerate(out):
        if arg == ROS_ARGS:
            inside = True
        elif arg == END_ROS_ARGS:
            inside = False
        elif inside and arg == PARAMS_FILE and i + 1 < len(out):
            path = find_config(out[i + 1], "params")
            sections(path)                 # refused here, not as rcl's traceback
            out[i + 1] = str(path)
            files.append(path)
    return out, files


def sections(path: Path) -> list[str]:
    """The node keys of a params file; ConfigError when it is no ROS params file."""
    data = yaml_files.load(path, "params file")
    expected = f"expected `/<namespace>/<node>: {{{PARAMETERS_KEY}: {{...}}}}`"
    if not isinstance(data, dict) or not data:
        raise ConfigError(f"{path}: not a ROS params file ({expected})")
    for key, value in data.items():
        if not isinstance(value, dict) or not isinstance(value.get(PARAMETERS_KEY), dict):
            raise ConfigError(
                f"{path}: '{key}' is not a node section ({expected}); a scenario file goes "
                "to the sim_bridge (`mrr bridge --scenario`, `-p scenario:=`)")
    return [str(k) for k in data]


def _pattern(key: str) -> re.Pattern:
    key = key if key.startswith("/") else "/" + key
    parts = (re.escape(p) for p in re.split(r"(/\*\*|\*)", key))
    text = "".join({re.escape("/**"): "(/[^/]+)*", re.escape("*"): "[^/]+"}.get(p, p)
                   for p in parts)
    return re.compile(text + r"\Z")


def applies(key: str, node: str) -> bool:
    """Whether the section ``key`` of a params file is meant for the node ``node`` (fully
    qualified name)."""
    return _pattern(key).match(node) is not None


def check_sections(files: Iterable[Path], node: str) -> None:
    """ConfigError for a params file with no section for ``node``."""
    for path in files:
        keys = sections(path)
        if not any(applies(k, node) for k in keys):
            raise ConfigError(f"{path}: no section for {node} (the file has "
                              f"{', '.join(keys)})")
