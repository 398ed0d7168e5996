"""Backends for formulas written once: NumPy for batches, ``math`` for one state, JAX inside
the fused training loops (:func:`jax_namespace`, :mod:`pathrl.rl.fused`).

The envs step one state at a time, where NumPy's per-call overhead (about a microsecond a call)
would dominate; the planner, the plots and the exercises evaluate whole arrays. A formula written
against this small namespace (``abs, minimum, maximum, clip, where, cos, sin, tanh, hypot,
atan2``) runs on either, so both uses share one definition.
"""

from __future__ import annotations

import math
from types import ModuleType

import numpy as np


def namespace(name: str, **functions) -> ModuleType:
    """The functions as attributes of a module object named ``name``.

    A module rather than a ``SimpleNamespace``: CPython specialises ``m.cos(x)`` for a module
    (its attribute cache), whereas on a plain object it looks the name up in full at every call,
    which the per-step formulas do a few times each.
    """
    m = ModuleType(f"{__name__}.{name}")
    vars(m).update(functions)
    return m


def _minimum(a, b):
    return b if b < a else a  # builtin ``min(a, b)`` without its argument parsing: faster on two floats


def _maximum(a, b):
    return b if b > a else a  # builtin ``max(a, b)``, likewise


def _clip(a, lo, hi):
    return lo if a < lo else (hi if a > hi else a)


def _where(cond, a, b):
    return a if cond else b


SCALAR = namespace(
    "scalar",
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

def _array_namespace(name: str, xp) -> ModuleType:
    """The namespace over an array module with NumPy's names (NumPy itself, ``jax.numpy``)."""
    return namespace(
        name,
        abs=xp.abs,
        minimum=xp.minimum,
        maximum=xp.maximum,
        clip=xp.clip,
        where=xp.where,
        cos=xp.cos,
        sin=xp.sin,
        tanh=xp.tanh,
        hypot=xp.hypot,
        atan2=xp.arctan2,
    )


ARRAY = _array_namespace("array", np)


def jax_namespace() -> ModuleType:
    """The same namespace over ``jax.numpy``, for formulas traced inside a compiled loop
    (:mod:`pathrl.rl.fused.env`). JAX is imported here, not at module import: it is an extra."""
    import jax.numpy as jnp

    return _array_namespace("jax", jnp)
