"""Input validation shared by every layer: one message format, one exception type."""

from __future__ import annotations

import math
from typing import Any

__all__ = ["ParameterError", "check_finite", "check_positive", "check_range"]


class ParameterError(ValueError):
    """A parameter is outside its accepted range.

    The message always names the parameter, its value and the accepted range, so the
    command line can print it as is (one line, exit code 2).
    """

    def __init__(self, name: str, value: Any, accepted: str):
        self.name = name
        self.value = value
        self.accepted = accepted
        super().__init__(f"{name} = {value!r} is invalid; accepted: {accepted}")


def _as_float(name: str, value: Any, accepted: str) -> float:
    try:
        x = float(value)
    except (TypeError, ValueError):
        raise ParameterError(name, value, accepted) from None
    if not math.isfinite(x):
        raise ParameterError(name, value, accepted + " (finite)")
    return x


def check_finite(name: str, value: Any) -> float:
    """Return `value` as a float, or raise if it is not a finite number."""
    return _as_float(name, value, "a finite real number")


def check_positive(name: str, value: Any, unit: str = "") -> float:
    """Return `value` as a float, or raise unless it is finite and > 0."""
    accepted = f"> 0 {unit}".rstrip()
    x = _as_float(name, value, accepted)
    if not x > 0:
        raise ParameterError(name, value, accepted)
    return x


def check_range(
    name: str,
    value: Any,
    lo: float,
    hi: float,
    *,
    lo_open: bool = False,
    hi_open: bool = False,
    unit: str = "",
) -> float:
    """Return `value` as a float, or raise unless it lies in the stated interval."""
    accepted = (
        f"{'(' if lo_open else '['}{lo:g}, {hi:g}{')' if hi_open else ']'} {unit}".rstrip()
    )
    x = _as_float(name, value, accepted)
    ok_lo = x > lo if lo_open else x >= lo
    ok_hi = x < hi if hi_open else x <= hi
    if not (ok_lo and ok_hi):
        raise ParameterError(name, value, accepted)
    return x
