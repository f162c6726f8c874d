"""YAML files of settings (params files, scenarios, thresholds) read with a one-line error.

:func:`load` raises :class:`~mrr_ftc_nodes.core.schema.ConfigError` naming the file and, for
a YAML syntax error, the line, the column and the problem (PyYAML's own message spans several
lines and quotes the text).
"""
from __future__ import annotations

from pathlib import Path
from typing import Any

import yaml

from mrr_ftc_nodes.core.schema import ConfigError


def load(path: str | Path, what: str = "file") -> Any:
    """The YAML document of ``path``; ConfigError when unreadable or not valid YAML."""
    try:
        text = Path(path).read_text()
    except OSError as exc:
        raise ConfigError(f"{path}: cannot read {what} ({exc.strerror})") from exc
    try:
        return yaml.safe_load(text)
    except yaml.YAMLError as exc:
        mark = getattr(exc, "problem_mark", None)
        where = f" at line {mark.line + 1}, column {mark.column + 1}" if mark else ""
        problem = getattr(exc, "problem", None) or str(exc).splitlines()[0]
        raise ConfigError(f"{path}: not valid YAML{where}: {problem}") from exc
