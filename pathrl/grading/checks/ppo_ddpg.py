"""Unit 03, PPO and DDPG: the PPO-clip loss (Eqs. 16-17 of the path-following paper), the DDPG
critic target and the soft target update (Lillicrap et al., 2016)."""

from __future__ import annotations

import numpy as np

from pathrl.grading.questions import Case, Question
from pathrl.rl.objectives import ddpg_target, ppo_clip_loss, soft_update

UNIT = "03_ppo_ddpg"


def _logps(rng: np.random.Generator, ratios) -> tuple[np.ndarray, np.ndarray]:
    old = np.log(rng.uniform(0.05, 0.95, size=len(ratios)))
    return old + np.log(ratios), old


def _ppo_cases(rng: np.random.Generator) -> list[Case]:
    inside = rng.uniform(0.85, 1.15, 8)
    above = rng.uniform(1.3, 2.0, 8)
    below = rng.uniform(0.3, 0.7, 8)
    n = 64
    mixed_adv = rng.normal(size=n)
    return [
        Case("ratios inside [1 - eps, 1 + eps]: nothing is clipped", (*_logps(rng, inside), rng.normal(size=8), 0.2)),
        Case("ratios above 1 + eps with positive advantages: clipped", (*_logps(rng, above), rng.uniform(0.5, 2, 8), 0.2)),
        Case("ratios below 1 - eps with negative advantages: clipped", (*_logps(rng, below), -rng.uniform(0.5, 2, 8), 0.2)),
        Case("ratios above 1 + eps with negative advantages: NOT clipped", (*_logps(rng, above), -rng.uniform(0.5, 2, 8), 0.2)),
        Case("a random batch of 64 samples, eps = 0.1", (*_logps(rng, rng.uniform(0.5, 1.5, n)), mixed_adv, 0.1)),
    ]


def _ddpg_cases(rng: np.random.Generator) -> list[Case]:
    n = 32
    return [
        Case("no transition terminated: y = r + gamma Q'", (np.array([1.0, -0.5]), np.array([10.0, 4.0]), np.array([False, False]), 0.9)),
        Case("a terminated transition keeps only its reward", (np.array([1.0, 1.0]), np.array([10.0, 10.0]), np.array([False, True]), 0.9)),
        Case("gamma = 0: the target is the reward", (rng.normal(size=5), rng.normal(size=5), rng.random(5) < 0.3, 0.0)),
        Case("a random batch of 32, gamma = 0.99", (rng.normal(size=n), rng.normal(size=n), rng.random(n) < 0.2, 0.99)),
    ]


def _params(rng: np.random.Generator) -> dict:
    return {"w1": rng.normal(size=(4, 3)), "b1": rng.normal(size=3), "w2": rng.normal(size=(3, 1))}


def _soft_cases(rng: np.random.Generator) -> list[Case]:
    return [
        Case("tau = 0.005 on a dict of network parameters", (_params(rng), _params(rng), 0.005)),
        Case("tau = 1 copies the source", (_params(rng), _params(rng), 1.0)),
        Case("tau = 0 keeps the target", (_params(rng), _params(rng), 0.0)),
        Case("a list of parameter arrays, tau = 0.1", ([rng.normal(size=3), rng.normal(size=(2, 2))], [rng.normal(size=3), rng.normal(size=(2, 2))], 0.1)),
    ]


QUESTIONS = [
    Question(
        id="q1",
        unit=UNIT,
        title="the PPO-clip loss, Eqs. 16-17",
        points=3,
        function="ppo_clip_loss",
        params=("logp_new", "logp_old", "advantage", "epsilon"),
        reference=ppo_clip_loss,
        make_cases=_ppo_cases,
        seed=301,
        forbidden=("pathrl.rl.objectives.ppo_clip_objective", "pathrl.rl.objectives.probability_ratio"),
        hint="r = exp(logp_new - logp_old) (Eq. 17); the per-sample objective is min(r A, clip(r, 1 - eps, 1 + eps) A) "
        "(Eq. 16), and the loss is minus its mean: a single number.",
    ),
    Question(
        id="q2",
        unit=UNIT,
        title="the DDPG critic target",
        points=2,
        function="ddpg_target",
        params=("reward", "next_q", "terminated", "gamma"),
        reference=ddpg_target,
        make_cases=_ddpg_cases,
        seed=302,
        hint="y = r + gamma (1 - terminated) Q'(s', mu'(s')): a terminated transition has no future value.",
    ),
    Question(
        id="q3",
        unit=UNIT,
        title="the DDPG soft target update",
        points=2,
        function="soft_update",
        params=("target", "source", "tau"),
        reference=soft_update,
        make_cases=_soft_cases,
        seed=303,
        pure=True,
        hint="new = tau * source + (1 - tau) * target for every parameter; build a new dict (or list) of new arrays, "
        "and do not change target in place.",
    ),
]
