"""Two backends for formulas written once: NumPy for batches, ``math`` for one state.

The envs step one state at a time, where NumPy's per-call overhead (about a microsecond a call)
would dominate; the planner, the plots and the exercises evaluate whole arrays. A formula written
against this small namespace (``abs, minimum, maximum, clip, where, cos, sin, tanh, hypot,
atan2``) runs on either, so both uses share one definition.
"""

from __future__ import annotations

import math
from types import SimpleNamespace

import numpy as np


def _minimum(a, b):
    return b if b < a else a  # builtin ``min(a, b)`` without its argument parsing: faster on two floats


def _maximum(a, b):
    return b if b > a else a  # builtin ``max(a, b)``, likewise


def _clip(a, lo, hi):
    return lo if a < lo else (hi if a > hi else a)


def _where(cond, a, b):
    return a if cond else b


SCALAR = SimpleNamespace(
    abs=abs,
    minimum=_minimum,
    maximum=_maximum,
    clip=_clip,
    where=_where,
    cos=math.cos,
    sin=math.sin,
    tanh=math.tanh,
    hypot=math.hypot,
    atan2=math.atan2,
)

ARRAY = SimpleNamespace(
    abs=np.abs,
    minimum=np.minimum,
    maximum=np.maximum,
    clip=np.clip,
    where=np.where,
    cos=np.cos,
    sin=np.sin,
    tanh=np.tanh,
    hypot=np.hypot,
    atan2=np.arctan2,
)
