"""Argument checks of the plant: module lists, per-joint vectors and joint indices.

ValueError messages name the offending entry the way the scenario file does (``modules[1].name``,
``q0[2]``), as the plant's setters and constructor report them. The checks of single values
(real, >= 0) and of each module are :mod:`.hardware`'s. No paper equation of its own.
"""
from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from .hardware import ModuleHardware, real_number

__all__ = ["joint_index", "joint_vector", "validate_modules"]


def validate_modules(hardware) -> tuple[ModuleHardware, ...]:
    """The modules as a tuple, each validated, names unique."""
    if isinstance(hardware, (str, bytes)) or not isinstance(hardware, Sequence):
        raise ValueError(f"modules: must be a sequence of ModuleHardware, got "
                         f"{type(hardware).__name__}")
    if len(hardware) == 0:
        raise ValueError("modules: must contain at least one module")
    seen: dict[str, int] = {}
    for i, module in enumerate(hardware):
        path = f"modules[{i}]"
        if not isinstance(module, ModuleHardware):
            raise ValueError(f"{path}: must be a ModuleHardware, got "
                             f"{type(module).__name__}")
        module.validate(path)
        if module.name in seen:
            raise ValueError(f"{path}.name: duplicate of modules[{seen[module.name]}].name "
                             f"{module.name!r}")
        seen[module.name] = i
    return tuple(hardware)


def joint_vector(values, n: int, name: str) -> list[float]:
    """`values` as n finite floats (None: zeros)."""
    if values is None:
        return [0.0] * n
    if isinstance(values, (str, bytes)) or len(values) != n:
        raise ValueError(f"{name}: must have {n} entries, got {values!r}")
    return [real_number(x, f"{name}[{i}]") for i, x in enumerate(values)]


def joint_index(index: int, n: int) -> int:
    """`index` as a joint index in [0, n)."""
    if isinstance(index, bool) or not isinstance(index, (int, np.integer)) \
            or not 0 <= index < n:
        raise ValueError(f"index: must be an integer in [0, {n}), got {index!r}")
    return int(index)
