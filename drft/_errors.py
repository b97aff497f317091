"""Input validation shared by every layer: one message format, one exception type.

The `check_*` helpers return the value as a Python float, so callers compute with what
was checked: a bool (`True` is not 1 m/s), a string (`"2"`), a complex number or an array
of more than one element is refused, never converted behind the caller's back. A traced
JAX value (inside `jax.jit`, `jax.vmap`, `jax.grad`) cannot be checked: it is refused with
a message saying that concrete numbers are needed, and that batching over parameters goes
through `drft.Coefficients`.
"""

from __future__ import annotations

import math
from typing import Any

__all__ = ["ParameterError", "ConcreteValueRequired", "check_positive", "check_range"]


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


class ConcreteValueRequired(ParameterError):
    """A parameter that must be checked (a `Medium`, an `Impactor`, `drft.coefficients`) is
    a traced JAX value: it may be valid, but it cannot be checked inside a transformation."""

    def __init__(self, name: str, value: Any, accepted: str):
        super().__init__(name, value, accepted)
        self.args = (
            f"{name} is a traced JAX value ({type(value).__name__}): it needs a concrete number ({accepted}), "
            "so build Medium, Impactor and drft.coefficients(...) outside jit/vmap/grad; to batch or "
            "differentiate over parameters, transform over drft.Coefficients (k_alpha, k_lam, k_coh) instead",
        )

    def __str__(self) -> str:
        return self.args[0]


def _is_traced(value: Any) -> bool:
    try:
        from jax.core import Tracer
    except ImportError:  # pragma: no cover - jax is a dependency of drft
        return False
    return isinstance(value, Tracer)


def _as_float(name: str, value: Any, accepted: str) -> float:
    if _is_traced(value):
        raise ConcreteValueRequired(name, value, accepted)
    kind = getattr(getattr(value, "dtype", None), "kind", None)
    if isinstance(value, (bool, str, bytes, complex)) or kind in ("b", "c", "U", "S", "O"):
        raise ParameterError(name, value, f"{accepted} (a real number, not a {type(value).__name__})")
    if getattr(value, "ndim", 0) != 0:
        raise ParameterError(name, value, f"{accepted} (one number, not an array)")
    try:
        x = float(value)
    except (TypeError, ValueError, OverflowError):
        raise ParameterError(name, value, accepted) from None
    if not math.isfinite(x):
        raise ParameterError(name, value, accepted + " (finite)")
    return x


def check_positive(name: str, value: Any, unit: str = "") -> float:
    """Return `value` as a float, or raise unless it is a finite real number > 0 (bools and strings refused)."""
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
    """Return `value` as a float, or raise unless it is a finite real number in the stated interval.

    Bools and strings are refused; an infinite bound (`math.inf`) only means "unbounded":
    the value itself must be finite.
    """
    accepted = f"{'(' if lo_open else '['}{lo:g}, {hi:g}{')' if hi_open else ']'} {unit}".rstrip()
    x = _as_float(name, value, accepted)
    ok_lo = x > lo if lo_open else x >= lo
    ok_hi = x < hi if hi_open else x <= hi
    if not (ok_lo and ok_hi):
        raise ParameterError(name, value, accepted)
    return x
