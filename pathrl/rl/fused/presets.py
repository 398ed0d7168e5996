"""SB3's constructor defaults, for the fused dataclasses' ``from_preset``.

A preset of :data:`pathrl.rl.agents.PRESETS` lists only the arguments it sets; SB3 takes the rest
from its constructor's defaults. The fused dataclasses default to the ``"sb2"`` preset instead, so
``from_preset`` starts from :func:`sb3_defaults` (read from the class's signatures, not copied)
and a preset that leaves a setting to SB3 ("path_following", "spinning_up") gets SB3's value.
"""

from __future__ import annotations

import inspect


def sb3_defaults(cls: type, keys) -> dict:
    """The defaults of ``cls(...)``'s keyword arguments named in ``keys``, read from the
    ``__init__`` signatures along its MRO (a subclass's default replaces its parent's)."""
    keys, out = set(keys), {}
    for klass in reversed(cls.__mro__):
        init = klass.__dict__.get("__init__")
        if init is None or klass is object:
            continue
        for name, p in inspect.signature(init).parameters.items():
            if name in keys and p.default is not inspect.Parameter.empty:
                out[name] = p.default
    return out
