"""Config leaves: the error type, the field declaration with unit and bounds, the state and leg names."""

from __future__ import annotations

import dataclasses
from typing import Any

STATE_NAMES: tuple[str, ...] = (
    "roll", "pitch", "yaw", "px", "py", "pz", "wx", "wy", "wz", "vx", "vy", "vz",
)
"""The 12 body-state elements in the order of eq. 6 of the paper."""

LEG_NAMES: tuple[str, ...] = ("FL", "FR", "RL", "RR")


class ConfigError(ValueError):
    """A params file that cannot be used; the message names the field and value."""


def param(unit: str, lo: float | None = None, hi: float | None = None,
          doc: str = "", length: int | None = None) -> Any:
    """Declare a config leaf with its unit, inclusive bounds and (for lists) length."""
    return dataclasses.field(metadata={"unit": unit, "lo": lo, "hi": hi, "doc": doc, "length": length})


