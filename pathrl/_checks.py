"""Argument checks that fail early with a message naming the parameter and its allowed range."""

from __future__ import annotations

import math
from numbers import Real

import numpy as np


def _is_real(value) -> bool:
    return isinstance(value, (Real, np.floating, np.integer)) and not isinstance(value, bool)


def check_real(name: str, value, *, low=-math.inf, high=math.inf, low_open=False, high_open=False):
    """Return ``value`` as a float if it is a finite real in the range, else raise ValueError."""
    lo_b, hi_b = ("(" if low_open else "["), (")" if high_open else "]")
    allowed = f"{lo_b}{low}, {high}{hi_b}"
    if not _is_real(value) or not math.isfinite(float(value)):
        raise ValueError(f"{name} must be a finite real number in {allowed}, got {value!r}")
    v = float(value)
    if v < low or v > high or (low_open and v == low) or (high_open and v == high):
        raise ValueError(f"{name} must be in {allowed}, got {v!r}")
    return v


def check_positive(name: str, value) -> float:
    """A finite real > 0."""
    return check_real(name, value, low=0.0, low_open=True)


def check_int(name: str, value, *, low=None, high=None) -> int:
    """An integer (Python or NumPy) within [low, high]."""
    if isinstance(value, bool) or not isinstance(value, (int, np.integer)):
        if _is_real(value) and float(value).is_integer():
            value = int(value)
        else:
            raise ValueError(f"{name} must be an integer, got {value!r}")
    v = int(value)
    if (low is not None and v < low) or (high is not None and v > high):
        lo = "-inf" if low is None else low
        hi = "inf" if high is None else high
        raise ValueError(f"{name} must be an integer in [{lo}, {hi}], got {v}")
    return v


def check_interval(name: str, bounds, *, low=-math.inf, high=math.inf) -> tuple[float, float]:
    """A pair (lo, hi) of finite reals with lo < hi, both inside [low, high]."""
    try:
        lo, hi = bounds
    except (TypeError, ValueError):
        raise ValueError(f"{name} must be a pair (low, high), got {bounds!r}") from None
    lo = check_real(f"{name}[0]", lo, low=low, high=high)
    hi = check_real(f"{name}[1]", hi, low=low, high=high)
    if not lo < hi:
        raise ValueError(f"{name} must satisfy low < high, got ({lo}, {hi})")
    return lo, hi


_NDARRAY = np.ndarray
#: The dtypes of :func:`check_action`'s fast path, float32 (that of the envs' Box spaces) first.
_FAST_DTYPES = (np.dtype(np.float32), np.dtype(np.float64))


def check_action(action, shape: tuple[int, ...]) -> list[float]:
    """An action of ``shape`` as a flat list of finite floats.

    NaN or infinite actions raise ValueError rather than propagating NaNs into the state. A list
    is returned because the envs step one state with ``math``, which is faster on floats.
    """
    if type(action) is _NDARRAY and action.dtype in _FAST_DTYPES and action.shape == shape:
        values = action.tolist()  # the common case, without a float64 copy
        total = sum(values)
        if total - total == 0.0:  # all finite (a NaN or inf makes this NaN): the per-step fast path
            return values
    else:
        try:
            a = np.asarray(action, dtype=np.float64)
        except (TypeError, ValueError):
            raise ValueError(f"action must be a numeric array of shape {shape}, got {action!r}") from None
        if a.size != math.prod(shape):
            raise ValueError(f"action must have shape {shape}, got shape {a.shape}")
        values = a.ravel().tolist()
    if not all(map(math.isfinite, values)):
        raise ValueError(f"action must be finite (no NaN or inf), got {values}")
    return values
