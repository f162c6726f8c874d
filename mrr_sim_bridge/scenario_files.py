"""Scenario and params files as the tools name them: found by name or path, with ``--set``
overrides applied.

* :func:`resolve_config`: a path as given, else a file under the package's ``config/``
  (``paper_sec5``, ``scenarios/paper_sec5.yaml``; params files under ``config/params/``);
* :func:`apply_overrides`: ``--set key=value`` assignments on a scenario mapping;
* :func:`load_scenario_raw`: both, plus a ``thresholds_file`` given relative.

Used by the ``mrr`` command, the campaign and the soak harness.
"""
from __future__ import annotations

from pathlib import Path

import yaml

from mrr_ftc_nodes.core.params import ConfigError
from mrr_ftc_nodes.share import find_config
from mrr_sim_bridge import scenario


def resolve_config(path: str, folder: str = "scenarios") -> Path:
    """A path as given, else relative to the package's config/ (``scenarios/paper_sec5.yaml``
    or just ``paper_sec5``; ``folder="params"`` for a params file)."""
    return find_config(path, folder)


def apply_overrides(raw: dict, assignments: list[str]) -> dict:
    """``--set a.b=1`` and ``--set modules.*.detector.threshold=0.02`` on a scenario mapping;
    ``--set key=null`` removes the field."""
    for item in assignments:
        key, sep, text = item.partition("=")
        if not sep or not key:
            raise ConfigError(f"--set {item}: expected KEY=VALUE")
        value = yaml.safe_load(text)
        parts = key.split(".")
        targets = [raw]
        for part in parts[:-1]:
            nxt = []
            for t in targets:
                if isinstance(t, list):
                    if part == "*":
                        nxt.extend(t)
                    elif part.isdigit() and int(part) < len(t):
                        nxt.append(t[int(part)])
                    else:
                        raise ConfigError(f"--set {key}: no list item {part!r}")
                elif isinstance(t, dict):
                    nxt.append(t.setdefault(part, {}))
                else:
                    raise ConfigError(f"--set {key}: {part!r} is not a mapping")
            targets = nxt
        for t in targets:
            if not isinstance(t, dict):
                raise ConfigError(f"--set {key}: cannot set a field of a {type(t).__name__}")
            if value is None:
                t.pop(parts[-1], None)
            else:
                t[parts[-1]] = value
    return raw


def load_scenario_raw(path: str, overrides: list[str]) -> dict:
    """The scenario mapping of ``path`` (see :func:`resolve_config`) with ``overrides``
    applied, not yet validated."""
    file = resolve_config(path)
    raw = apply_overrides(scenario.load_raw(file), overrides)
    thresholds = raw.get("thresholds_file")
    if isinstance(thresholds, str) and not Path(thresholds).is_absolute():
        # given with --set: relative to the working folder if it is there, else to the scenario
        here = Path(thresholds)
        raw["thresholds_file"] = str(here.resolve() if here.exists()
                                     else (file.parent / thresholds).resolve())
    return raw
