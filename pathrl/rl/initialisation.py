"""Network initialisation as Stable Baselines 2 had it, for SB3 models.

SB2 built every layer of SAC's actor and critics with ``tf.layers.dense`` and its defaults: a
Glorot-uniform kernel and a zero bias (``stable_baselines/common/tf_layers.py`` line 57, the hidden
layers; ``stable_baselines/sac/policies.py`` lines 198 and 201, the mean and log-std heads, and
252 and 256, the Q heads; github:hill-a/stable-baselines at 259f278). SB3 keeps PyTorch's
``nn.Linear`` default (Kaiming-uniform kernel with ``a = sqrt(5)`` and a uniform, non-zero bias),
and sbx flax's ``Dense`` default (LeCun-normal kernel, zero bias). :func:`sb2_dense_init` gives an
SB3 model SB2's, so that an ablation can tell the initialisation from the backend
(``sac_init`` in :mod:`pathrl.experiments.exploration_ablations`). The fused backend's SAC draws
the same initialisation in JAX (``SAC(net_init="sb2")``, :func:`pathrl.rl.fused.nets.glorot_uniform_init`).

SB2's DDPG networks differ from its SAC's beyond the initialisation (``stable_baselines/ddpg/policies.py``
at 259f278): Glorot-uniform hidden layers with zero biases (lines 136 and 157), but output kernels
uniform in ±3e-3 (lines 140-142 and 165-167), and a critic that joins the action after its first
hidden layer (lines 161-162), not at its input. The fused DDPG builds those networks
(``DDPG(net_init="sb2")``, :mod:`pathrl.rl.fused.ddpg`; the ``ddpg_sb2_nets`` ablation); on SB3,
:func:`sb2_dense_init` gives DDPG SB2's hidden-layer init only. The fused PPO does not implement
``init``.
"""

from __future__ import annotations

#: The initialisations :func:`apply_init` knows: None keeps the backend's own.
INITS = (None, "sb2")
#: The fused backend's algorithms that implement ``init="sb2"``: SAC's ``net_init``
#: (:mod:`pathrl.rl.fused.sac`, SB2's SAC init) and DDPG's (:mod:`pathrl.rl.fused.ddpg`, SB2's DDPG
#: networks: init and the critic's late action input).
FUSED_INIT_ALGOS = ("sac", "ddpg")


def sb2_dense_init(model):
    """Re-initialise every ``nn.Linear`` of an SB3 ``model``'s policy as ``tf.layers.dense`` does
    (Glorot-uniform weights, zero biases), then copy the online networks into their targets, as
    SB3 does at construction. Draws from torch's global generator, which ``make_agent`` has
    seeded, so the same seed gives the same networks. Returns ``model``.

    That is SB2's SAC init on every layer. For DDPG it is SB2's hidden-layer init only: SB2's DDPG
    drew its output kernels uniform in ±3e-3 (``stable_baselines/ddpg/policies.py`` lines 140-142
    and 165-167), which this leaves Glorot, and joined the action after the critic's first hidden
    layer (lines 161-162), where SB3's critic keeps it at the input. SB2's DDPG networks in full are
    the fused backend's (``DDPG(net_init="sb2")``)."""
    import torch as th
    from torch import nn

    with th.no_grad():
        for module in model.policy.modules():
            if isinstance(module, nn.Linear):
                nn.init.xavier_uniform_(module.weight)
                nn.init.zeros_(module.bias)
        for online, target in (("critic", "critic_target"), ("actor", "actor_target")):
            if getattr(model.policy, target, None) is not None:
                getattr(model.policy, target).load_state_dict(getattr(model.policy, online).state_dict())
    return model


def check_init(init: str | None, backend: str, algo: str | None = None) -> str | None:
    """``init`` if it is one of :data:`INITS` and ``backend`` can apply it to ``algo`` (SB3: any;
    fused: :data:`FUSED_INIT_ALGOS`; sbx: none), else a ValueError."""
    if init not in INITS:
        raise ValueError(f"init must be one of {list(INITS)}, got {init!r}")
    if init is None or backend == "sb3":
        return init
    if backend == "fused":
        if algo not in FUSED_INIT_ALGOS:
            raise ValueError(f"init={init!r} on the fused backend is implemented for {list(FUSED_INIT_ALGOS)} "
                             f"only, got algo={algo!r}: use backend='sb3'")
        return init
    raise ValueError(f"init={init!r} needs backend='sb3' (torch layers) or 'fused' "
                     f"({', '.join(a.upper() for a in FUSED_INIT_ALGOS)}), got {backend!r}")


def apply_init(model, init: str | None, backend: str):
    """``model`` with the initialisation ``init`` (one of :data:`INITS`) on ``backend``."""
    return model if check_init(init, backend) is None else sb2_dense_init(model)
