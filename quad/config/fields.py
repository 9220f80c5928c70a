"""Config leaves: the error type, the field declaration with unit and bounds, the state and leg names."""

from __future__ import annotations

import dataclasses
from typing import Any

STATE_NAMES: tuple[str, ...] = (
    "roll", "pitch", "yaw", "px", "py", "pz", "wx", "wy", "wz", "vx", "vy", "vz",
)
"""The 12 body-state elements in the order of eq. 6 of the paper."""

LEG_NAMES: tuple[str, ...] = ("FL", "FR", "RL", "RR")

Q_MAX = 1e6
"""The one upper bound on every Q weight: mpc.q_sets, the sampled and searched ranges (collect,
optimise, baselines: the tuners' search spaces), ``quad sim --q`` and every Q schedule read."""


class ConfigError(ValueError):
    """A params file (or a command-line value) that cannot be used; the message names the field and value."""


SHORT_CHARS = 60
"""At most this many characters of an offending value appear in a message (a value may be huge)."""


def short(value: Any, limit: int = SHORT_CHARS, *, quote: bool = True) -> str:
    """``repr(value)`` (or ``str`` with quote=False), cut to ``limit`` characters with its full length noted."""
    try:
        text = repr(value) if quote else str(value)
    except (ValueError, RecursionError):               # an int too long for repr, a self-referencing list
        text = f"<{type(value).__name__}>"
    text = text.replace("\n", " ")
    if len(text) <= limit:
        return text
    return f"{text[:limit]}... ({len(text)} chars)"


def param(unit: str, lo: float | None = None, hi: float | None = None,
          doc: str = "", length: int | None = None) -> Any:
    """Declare a config leaf with its unit, inclusive bounds and (for lists) length."""
    return dataclasses.field(metadata={"unit": unit, "lo": lo, "hi": hi, "doc": doc, "length": length})


