"""Ablations of the path-following reproduction: ``pathrl reproduce path-following --ablation NAME``.

Each ablation is a grid of runs of :func:`pathrl.experiments.path_following.train_run` (one
runner job per run, so a rerun resumes), written to ``results/path_following/ablations/<NAME>/``
with a table (per cell: mean over seeds and a 95% bootstrap interval, with its n) and figures.

- ``exit_trap``: why PPO fails the warm-up. PPO and DDPG on ``UnicyclePath-v0``, exit rule
  (``on_leave``: terminate, penalty, clamp) x discount (0.99, 0.95) x preset (SB3's defaults,
  i.e. ``"path_following"``; ``"spinning_up"``), both with the paper's 64x64 ReLU networks, at
  Spinning Up's epoch structure (15 epochs of 4000 steps), the warm-up only, on the line where
  the trap was found (``"line_edge"``, 1 m from the field's edge), 5 seeds; plus PPO with the
  Spinning Up preset on the moved line (``"line"``), the one-factor check of the placement.
- ``figure3``: Fig. 3 at the paper's settings (Spinning Up preset, the paper's networks, the
  exit rule :data:`FIGURE3_EXIT_RULE`, 15 warm-up epochs of 4000 steps on the line, then random
  polylines, :data:`FIGURE3_EPOCHS` epochs in all), PPO and DDPG, 5 seeds.
- ``rotation``: Eq. 9 with and without its rotation term, and with a progress term
  (:data:`PROGRESS_REWARD`, the creeping check), PPO (Spinning Up preset) for 2e5 steps on random
  polylines, 5 seeds each; the spinning metric of :func:`pathrl.analysis.path_metrics.spinning`,
  speed and the speed-curvature correlation.
- ``ppo_update``: Spinning Up's PPO against SB3's defaults one setting at a time (lambda, log-std,
  initialisation, and the update itself), in the exit-trap grid's clamp cell, 5 seeds; and SB3's
  defaults at low exploration noise.
- ``curriculum``: DDPG and PPO (Spinning Up preset) with and without the curriculum, 10 seeds,
  Figure 3's budget; the completion-rate difference with its bootstrap interval.

The metric columns count every run: each aggregate reports its n, and a run whose value is
undefined (e.g. no cross-track error: it never reached the path) is counted as such.
"""

from __future__ import annotations

import collections
import dataclasses
import itertools
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from pathrl._checks import check_int
from pathrl.config import budget
from pathrl.experiments.path_following import with_backends
from pathrl.experiments.runner import Job, run_jobs

HERE = "pathrl.experiments.path_following"
OUT = Path("results/path_following/ablations")

#: Spinning Up's epoch (both algorithms' ``steps_per_epoch`` default) and Fig. 3's warm-up.
EPOCH = 4000
WARMUP_EPOCHS = 15
#: The exit rule of the Figure 3 (and rotation, curriculum) runs: "clamp", the field's edge a wall
#: and the episode going on. Why: the paper never says that an episode ends at the field's edge,
#: and of the three rules it is the only one under which PPO at the paper's settings (Spinning Up,
#: gamma 0.99) stops ending its warm-up episodes by leaving; it covered the most line in the last
#: warm-up epoch on the grid's first seeds (SB3's seed 0 and the fused seed 0: 0.68 and 0.88,
#: against 0.17 and 0.26 with the penalty and 0.04 and 0.03 terminating), chosen then and checked
#: on the grid's 5 seeds (``ablations/exit_trap/README.md``, NOTES.md).
FIGURE3_EXIT_RULE = "clamp"
#: The progress term of the creeping variant (``rotation`` ablation; the envs' ``progress_reward``):
#: full speed along the path pays 3 a step, about a quarter of Eq. 9's peak ``10 + pi``, so that
#: tracking still pays most, and under gamma 0.99 a robot at 1 m/s earns about 5x the progress
#: return of one at the 0.2 m/s floor.
PROGRESS_REWARD = 3.0
#: Epochs of the Figure 3 runs: the 15 warm-up epochs and 35 on random polylines (Spinning Up's
#: PPO default is ``epochs=50``, ``ppo.py`` line 89; the paper gives no total).
FIGURE3_EPOCHS = 50

#: The settings a cell may change one at a time (``Cell.agent``): ``argument: (name tag, label)``.
#: Spinning Up's PPO against SB3's defaults (:data:`pathrl.rl.agents.PRESETS`): lam 0.97 (ppo.py
#: l.90) against 0.95, log-std -0.5 (core.py l.84) against 0, PyTorch's default init against SB3's
#: orthogonal one; the rest is the update itself (80 full-batch steps with a KL stop and two
#: optimisers against 10 epochs of minibatches of 64, on 4000-step rollouts against 2048).
AGENT_OVERRIDES = {"gae_lambda": ("lam", "lambda"), "log_std_init": ("logstd", "log-std"),
                   "ortho_init": ("ortho", "orthogonal init")}
POLICY_KWARGS = ("log_std_init", "ortho_init")  # SB3 takes these in policy_kwargs
#: The log-std of the low-noise cell of ``ppo_update`` (std 0.2 of the action range): not the
#: paper's, it asks whether the Gaussian policy's exploration noise keeps PPO's training curve
#: (what Fig. 3 plots) below its deterministic policy's reward.
LOW_NOISE_LOG_STD = -1.6


def _setting(key: str, value) -> str:
    """``Cell.agent``'s pair as a label reads it: "lambda 0.95", "orthogonal init on"."""
    return f"{AGENT_OVERRIDES[key][1]} {('on' if value else 'off') if isinstance(value, bool) else f'{value:g}'}"


EXIT_RULES = ("terminate", "penalty", "clamp")
GAMMAS = (0.99, 0.95)
#: The exit rule x discount cells in the order they run: the earlier setting first, then the
#: one-factor changes from it, then the rest.
PRIORITY = (("terminate", 0.99), ("penalty", 0.99), ("terminate", 0.95), ("clamp", 0.99), ("penalty", 0.95),
            ("clamp", 0.95))
PRESET_NAMES = {"path_following": "SB3 defaults", "spinning_up": "Spinning Up"}


@dataclass(frozen=True)
class Cell:
    """One configuration of an ablation (all seeds of it share it)."""

    algo: str
    preset: str = "spinning_up"
    on_leave: str = "terminate"
    gamma: float = 0.99
    warmup_path: str = "line_edge"
    curriculum: bool = True
    rotation_penalty: bool = True
    progress_reward: float = 0.0
    epochs: int = WARMUP_EPOCHS
    #: ``(argument, value)`` pairs replacing single settings of the preset (:data:`AGENT_OVERRIDES`).
    agent: tuple = ()
    #: None: the fused backend where it runs the cell (:func:`~pathrl.experiments.path_following.job_backend`).
    backend: str | None = None
    extra: dict = field(default_factory=dict, compare=False, hash=False)

    @property
    def name(self) -> str:
        g = f"g{int(round(self.gamma * 100)):02d}"
        parts = [self.algo, {"path_following": "sb3", "spinning_up": "su"}[self.preset], self.on_leave, g,
                 self.warmup_path if self.curriculum else "random"]
        if not self.rotation_penalty:
            parts.append("norot")
        if self.progress_reward:
            parts.append(f"prog{self.progress_reward:g}")
        parts += [f"{AGENT_OVERRIDES[k][0]}{v:g}" for k, v in self.agent]
        return "-".join(parts) + f"-{self.epochs}x"

    @property
    def label(self) -> str:
        bits = [self.algo.upper(), PRESET_NAMES[self.preset], self.on_leave, f"gamma {self.gamma:g}"]
        if self.curriculum and self.warmup_path != "line_edge":
            bits.append(f"warm-up on '{self.warmup_path}'")
        if not self.curriculum:
            bits.append("no curriculum")
        if not self.rotation_penalty:
            bits.append("no rotation term")
        if self.progress_reward:
            bits.append(f"progress term {self.progress_reward:g}")
        bits += [_setting(k, v) for k, v in self.agent]
        return ", ".join(bits)

    def agent_kwargs(self, steps_per_epoch: int) -> dict:
        """The agent's discount, and for Spinning Up's PPO one rollout per epoch (its epoch is
        its rollout: ``ppo.py`` lines 223-224, 298-299)."""
        kw = dict(gamma=self.gamma)
        if self.algo == "ppo" and self.preset == "spinning_up" and steps_per_epoch != EPOCH:
            kw.update(n_steps=steps_per_epoch, batch_size=steps_per_epoch)
        for k, v in self.agent:
            if k in POLICY_KWARGS:
                kw.setdefault("policy_kwargs", {})[k] = v
            else:
                kw[k] = v
        return kw

    def job(self, seed: int, steps_per_epoch: int, n_eval_random: int, n_eval_star: int) -> Job:
        env_kwargs = dict(lookahead=0.3, on_leave=self.on_leave, gamma=self.gamma,
                          rotation_penalty=self.rotation_penalty)
        if self.progress_reward:  # only then, so that the other jobs keep their arguments
            env_kwargs["progress_reward"] = self.progress_reward
        kwargs = dict(
            algo=self.algo, env_key="path", curriculum=self.curriculum, seed=seed,
            steps_per_epoch=steps_per_epoch, epochs=self.epochs, warmup_epochs=WARMUP_EPOCHS,
            n_eval_random=n_eval_random, n_eval_star=n_eval_star, n_epoch_eval=2,
            env_kwargs=env_kwargs, agent_kwargs=self.agent_kwargs(steps_per_epoch), preset=self.preset, net="paper",
            warmup_path=self.warmup_path,
        )
        if self.backend is not None:
            kwargs["backend"] = self.backend
        return Job(f"{self.name}{steps_per_epoch}-s{seed}", f"{HERE}:train_run", kwargs)


def exit_trap_cells(algos=("ppo", "ddpg"), presets=("spinning_up", "path_following")) -> list[Cell]:
    """The exit-trap grid, in the order it is computed: per algorithm and preset, exit rule x
    discount; then the placement check."""
    cells = []
    for a, p in itertools.product(algos, presets):
        cells += [Cell(a, p, rule, g) for rule, g in PRIORITY]
        if a == "ppo" and p == "spinning_up":
            cells.append(Cell("ppo", "spinning_up", "terminate", 0.99, warmup_path="line"))
    return cells


def figure3_cells() -> list[Cell]:
    return [Cell(a, "spinning_up", FIGURE3_EXIT_RULE, 0.99, "line", epochs=FIGURE3_EPOCHS) for a in ("ppo", "ddpg")]


def rotation_cells() -> list[Cell]:
    """Eq. 9 as the paper has it, without its rotation term, and with the progress term added
    (:data:`PROGRESS_REWARD`; does Eq. 9 make the policy creep?)."""
    base = Cell("ppo", "spinning_up", FIGURE3_EXIT_RULE, 0.99, curriculum=False, epochs=50)
    return [base, dataclasses.replace(base, rotation_penalty=False),
            dataclasses.replace(base, progress_reward=PROGRESS_REWARD)]


def ppo_update_cells() -> list[Cell]:
    """Spinning Up's PPO against SB3's defaults, one difference at a time (:data:`AGENT_OVERRIDES`),
    in the exit-trap grid's cell where both learn (the clamp, gamma 0.99, 15 warm-up epochs): each of
    Spinning Up's three settings moved to SB3's value, all three at once (what is left is the update
    itself), two of SB3's moved to Spinning Up's, and SB3's defaults at low noise
    (:data:`LOW_NOISE_LOG_STD`). The two presets' own cells are the exit-trap grid's runs (``shares``)."""
    su, sb3 = Cell("ppo", "spinning_up", "clamp", 0.99), Cell("ppo", "path_following", "clamp", 0.99)
    to_sb3 = (("gae_lambda", 0.95), ("log_std_init", 0.0), ("ortho_init", True))
    return [su, sb3, *(dataclasses.replace(su, agent=(kv,)) for kv in to_sb3), dataclasses.replace(su, agent=to_sb3),
            dataclasses.replace(sb3, agent=(("gae_lambda", 0.97),)), dataclasses.replace(sb3, agent=(("log_std_init", -0.5),)),
            dataclasses.replace(sb3, agent=(("log_std_init", LOW_NOISE_LOG_STD),))]


def ppo_update_contrasts(cells) -> list[tuple[str, Cell, Cell]]:
    """Each changed cell against the preset it starts from, and the two presets against each other."""
    su, sb3 = cells[0], cells[1]
    pairs = [(f"{PRESET_NAMES[c.preset]} + {', '.join(_setting(k, v) for k, v in c.agent)} "
              f"vs {PRESET_NAMES[c.preset]}", c, su if c.preset == su.preset else sb3) for c in cells[2:]]
    return pairs + [("Spinning Up's update alone (its three settings at SB3's) vs SB3 defaults", cells[5], sb3),
                    ("Spinning Up vs SB3 defaults", su, sb3)]


def curriculum_cells() -> list[Cell]:
    """Figure 3's cells with and without the warm-up on the line. Without it the warm-up path is
    never drawn; it keeps the default placement, so that PPO's run is the rotation ablation's
    Eq. 9 cell exactly (the same job: ``ABLATIONS["curriculum"]["shares"]``)."""
    return [Cell(a, "spinning_up", FIGURE3_EXIT_RULE, 0.99, "line" if c else Cell.warmup_path, curriculum=c,
                 epochs=FIGURE3_EPOCHS) for a in ("ddpg", "ppo") for c in (True, False)]


#: The exit-trap cells whose 5 seeds run on SB3 as well (``backend_check``): the trap itself, the
#: exit rule that removes it, and DDPG's baseline.
CHECKED = (("ppo", "spinning_up", "terminate", 0.99, "line_edge"), ("ppo", "spinning_up", "clamp", 0.99, "line_edge"),
           ("ddpg", "spinning_up", "terminate", 0.99, "line_edge"))


def _key(c: Cell) -> tuple:
    return c.algo, c.preset, c.on_leave, c.gamma, c.warmup_path


def _first_pass(c: Cell) -> bool:
    """The cells whose seed 0 ran on SB3 before the fused backend took the grid over: the grid's
    order up to its 15th job (every PPO cell, then DDPG Spinning Up's terminate and penalty at
    0.99)."""
    return c.algo == "ppo" or (c.preset == "spinning_up" and c.gamma == 0.99 and c.on_leave in ("terminate", "penalty"))


def backend_check_cells() -> list[Cell]:
    """The exit-trap grid on SB3 (torch): the :data:`CHECKED` cells at every seed, the other cells
    of the grid's first pass (:func:`_first_pass`) at seed 0 only (``extra["seeds"]``)."""
    return [dataclasses.replace(c, backend="sb3", extra={} if _key(c) in CHECKED else {"seeds": 1})
            for c in exit_trap_cells() if _key(c) in CHECKED or _first_pass(c)]


ABLATIONS = {
    "exit_trap": dict(cells=exit_trap_cells, seeds=5, n_eval_random=5, n_eval_star=0),
    "backend_check": dict(cells=backend_check_cells, seeds=5, n_eval_random=5, n_eval_star=0),
    "figure3": dict(cells=figure3_cells, seeds=5, n_eval_random=20, n_eval_star=10),
    "rotation": dict(cells=rotation_cells, seeds=5, n_eval_random=20, n_eval_star=10),
    # the curriculum's runs with it (DDPG, PPO) and PPO's without it are figure3's and rotation's
    # Eq. 9 cell at seeds 0-4: the same jobs, read from there (``shares``) rather than run twice
    "curriculum": dict(cells=curriculum_cells, seeds=10, n_eval_random=20, n_eval_star=10,
                       shares=("figure3", "rotation")),
    "ppo_update": dict(cells=ppo_update_cells, seeds=5, n_eval_random=5, n_eval_star=0, shares=("exit_trap",)),
}


def ablation_cells(name: str) -> list[Cell]:
    """The cells of ablation ``name``; in quick mode the long runs keep the warm-up and 5 epochs
    after it."""
    cells = ABLATIONS[name]["cells"]()
    if name not in ("exit_trap", "backend_check", "ppo_update"):
        cells = [dataclasses.replace(c, epochs=budget(c.epochs, WARMUP_EPOCHS + 5)) for c in cells]
    return cells


def settings(name: str) -> dict:
    """The budget of an ablation through :func:`pathrl.config.budget`: full, epochs of 4000 env
    steps (Spinning Up's); quick mode, epochs of 100 steps, one seed, 2 evaluation paths."""
    if name not in ABLATIONS:
        raise ValueError(f"ablation must be one of {sorted(ABLATIONS)}, got {name!r}")
    a = ABLATIONS[name]
    return dict(
        steps_per_epoch=budget(EPOCH, 100),
        seeds=budget(a["seeds"], 1),
        n_eval_random=budget(a["n_eval_random"], 2),
        n_eval_star=budget(a["n_eval_star"], min(1, a["n_eval_star"])),
    )


def make_jobs(name: str, s: dict, cells=None, seed_major: bool = True) -> list[Job]:
    """Every cell x seed of the ablation ``name``. ``seed_major``: seed 0 of every cell first,
    then seed 1, ..., so that a grid cut short has every cell at nearly the same n."""
    cells = ablation_cells(name) if cells is None else cells
    pairs = [(c, seed) for seed in range(s["seeds"]) for c in cells] if seed_major else \
        [(c, seed) for c in cells for seed in range(s["seeds"])]
    pairs = [(c, seed) for c, seed in pairs if seed < c.extra.get("seeds", s["seeds"])]
    jobs = [c.job(seed, s["steps_per_epoch"], s["n_eval_random"], s["n_eval_star"]) for c, seed in pairs]
    if name in ("figure3", "rotation"):  # pure pursuit on the same evaluation paths
        env_kwargs = dict(lookahead=0.3, on_leave=FIGURE3_EXIT_RULE)
        jobs.append(Job(f"classical-path-{FIGURE3_EXIT_RULE}-ev{s['n_eval_random']}x{s['n_eval_star']}",
                        f"{HERE}:classical_run", dict(env_key="path", env_kwargs=env_kwargs,
                                                      n_eval_random=s["n_eval_random"],
                                                      n_eval_star=s["n_eval_star"])))
    return jobs


def run(name: str, seeds=None, jobs: int = 1, out=None, cells=None, progress: bool = True,
        report_only: bool = False) -> dict:
    """Run (or resume) the jobs of ablation ``name``; returns ``{job name: result or None}``.
    ``report_only``: run nothing, return the finished results (None for the others)."""
    from pathrl.experiments.runner import load_result

    s = settings(name)
    if seeds is not None:
        s["seeds"] = check_int("seeds", seeds, low=1)
    out = Path(OUT / name if out is None else out)
    jobs_ = with_backends(make_jobs(name, s, cells), out, fused=True)  # fused where it runs the cell
    shared = shared_runs(name, jobs_, out)
    own = [j for j in jobs_ if j.name not in shared]
    if report_only:
        return {**shared, **{j.name: load_result(out, j.name) for j in own}}
    return {**shared, **run_jobs(own, out, n_jobs=jobs, progress=progress, desc=f"ablation {name}")}


def shared_runs(name: str, jobs: list[Job], out) -> dict:
    """``{job name: result}`` for the jobs of ablation ``name`` finished in the folder of an ablation
    it shares runs with (``ABLATIONS[name]["shares"]``, beside ``out``) with exactly the same job
    arguments: the same seeded run, so it is read from there, not trained again or copied. A job
    finished in ``out`` itself stays ``out``'s."""
    from pathrl.experiments.runner import load_result

    out, found = Path(out), {}
    for other in ABLATIONS[name].get("shares", ()):
        for j in jobs:
            if j.name in found or (out / f"{j.name}.json").exists():
                continue
            r = load_result(out.parent / other, j.name)
            if r is not None and r.get("job", {}).get("kwargs") == j.kwargs:
                found[j.name] = {**r, "shared_from": other}
    return found


# ---------------------------------------------------------------- per-run numbers


def _curve(r: dict, key: str) -> np.ndarray:
    """A run's per-epoch array ``key`` as float64."""
    return np.asarray(r[key], dtype=np.float64)


def _warm(r: dict, key: str) -> np.ndarray:
    return _curve(r, key)[:WARMUP_EPOCHS]


def _nanmean(x) -> float:
    x = np.asarray(x, dtype=np.float64)
    return float(np.mean(x[np.isfinite(x)])) if np.isfinite(x).any() else np.nan


def _episode_weighted(r: dict, key: str, epochs=slice(0, WARMUP_EPOCHS)) -> float:
    """The mean of a per-episode quantity over the training episodes of ``epochs`` (the epoch
    means weighted by their numbers of episodes)."""
    if f"epoch_{key}" not in r:  # a classical tracker: no training episodes
        return np.nan
    v = _curve(r, f"epoch_{key}")[epochs]
    n = _curve(r, "epoch_n_episodes")[epochs]
    ok = np.isfinite(v) & (n > 0)
    return float((v[ok] * n[ok]).sum() / n[ok].sum()) if ok.any() else np.nan


#: ``(key, column title, per-run function, format)``: the warm-up numbers of the exit-trap table.
def _eq9_warm(r: dict) -> float:
    """Eq. 9's reward per step in the warm-up, without the exit penalty; undefined for a run made
    before it was recorded if that run paid a penalty (for the others it is the reward per step)."""
    if "epoch_eq9_reward_per_step" in r:
        return _nanmean(_warm(r, "epoch_eq9_reward_per_step"))
    on_leave = r.get("job", {}).get("kwargs", {}).get("env_kwargs", {}).get("on_leave", "terminate")
    return np.nan if on_leave == "penalty" else _nanmean(_warm(r, "epoch_reward_per_step"))


WARMUP_METRICS = [
    ("warmup_rps", "reward/step, warm-up (train; with the penalty)",
     lambda r: _nanmean(_warm(r, "epoch_reward_per_step")), "{:.2f}"),
    ("eq9_rps", "Eq. 9 reward/step, warm-up (train; no penalty)", _eq9_warm, "{:.2f}"),
    ("covered", "line covered per episode (train)", lambda r: _episode_weighted(r, "completion"), "{:.2f}"),
    ("covered_last", "line covered, last warm-up epoch (train)",
     lambda r: float(_warm(r, "epoch_completion")[-1]), "{:.2f}"),
    ("warmup_best", "best warm-up epoch (train)", lambda r: float(np.nanmax(_warm(r, "epoch_reward_per_step"))),
     "{:.2f}"),
    ("det_last5", "reward/step, last 5 warm-up epochs (deterministic)",
     lambda r: _nanmean(_warm(r, "epoch_det_reward_per_step")[-5:]), "{:.2f}"),
    ("left", "episodes ending by leaving", lambda r: _episode_weighted(r, "left_field"), "{:.2f}"),
    ("finished", "episodes finishing the line", lambda r: _episode_weighted(r, "finished"), "{:.2f}"),
    ("wall", "steps held at the edge (clamp)", lambda r: _episode_weighted(r, "wall_fraction"), "{:.3f}"),
    ("spin", "spinning steps (train)", lambda r: _episode_weighted(r, "spin_fraction"), "{:.3f}"),
]


#: The training curve over the epochs of the deterministic column (``det_last5``), so that the two
#: compare the same stretch: the warm-up mean counts DDPG's first 10,000 random steps (Spinning Up's
#: ``start_steps``), the same on every backend, which dilutes a later difference.
TRAIN_LAST5 = ("train_last5", "reward/step, last 5 warm-up epochs (train)",
               lambda r: _nanmean(_warm(r, "epoch_reward_per_step")[-5:]), "{:.2f}")


def _eval_metric(kind: str, key: str):
    return lambda r: float(r.get(f"metrics_{kind}", {}).get(key, np.nan))


EVAL_METRICS = [
    ("completion_rate", "completion rate (random)", _eval_metric("random", "completion_rate"), "{:.2f}"),
    ("mean_cte", "mean CTE after reaching the path [m] (random)", _eval_metric("random", "mean_cte"), "{:.3f}"),
    ("mean_cte_all", "mean CTE, whole episode [m] (random)", _eval_metric("random", "mean_cte_all"), "{:.3f}"),
    ("spin_eval", "spinning steps (random, deterministic)", _eval_metric("random", "spin_fraction"), "{:.3f}"),
    ("turns", "full turns per episode (random)", _eval_metric("random", "turns"), "{:.1f}"),
    ("speed_curv", "corr(speed, curvature ahead) (random)", _eval_metric("random", "speed_curvature_r"), "{:.2f}"),
    ("speed", "mean speed on the path [m/s] (random)", _eval_metric("random", "mean_speed"), "{:.2f}"),
    ("floor", "steps at the 0.2 m/s floor (random)", _eval_metric("random", "floor_fraction"), "{:.2f}"),
]


def _runs(cell: Cell, results: dict) -> list[dict]:
    prefix = cell.name
    return [r for k, r in sorted(results.items()) if r is not None and k.startswith(prefix) and not r.get("tracker")]


def _classical(results: dict) -> list[dict]:
    return [r for r in results.values() if r is not None and r.get("tracker")]


def cell_table(cells, results: dict, metrics, classical: bool = False) -> tuple[str, list[dict]]:
    """A markdown table, one row per cell: each metric's mean over seeds, its 95% bootstrap
    interval and n (:func:`pathrl.analysis.path_metrics.format_interval`); and the rows as dicts."""
    from pathrl.analysis.path_metrics import format_interval, mean_interval

    head = ["configuration", "runs"] + [m[1] for m in metrics]
    lines = ["| " + " | ".join(head) + " |", "|" + "---|" * len(head)]
    rows = []
    groups = [(c.label, _runs(c, results)) for c in cells]
    if classical:
        groups += [("pure pursuit (one deterministic run)", _classical(results))]
    for label, runs in groups:
        if not runs:
            continue
        row = dict(configuration=label, runs=len(runs))
        cells_txt = []
        for key, _, fn, fmt in metrics:
            iv = mean_interval([fn(r) for r in runs])
            row[key] = iv
            cells_txt.append(format_interval(iv, fmt))
        rows.append(row)
        lines.append(f"| {label} | {len(runs)} | " + " | ".join(cells_txt) + " |")
    return "\n".join(lines), rows


def contrast_table(pairs, results: dict, metrics, results_b: dict | None = None, mark: str = "holds",
                   head=("change", "runs")) -> str:
    """One row per ``(title, cell a, cell b)``: ``mean(a) - mean(b)`` for each metric, with its
    bootstrap interval, marked ``mark`` when the interval excludes 0. Cell b's runs come from
    ``results_b`` when given (e.g. the same cell on another backend), else from ``results``;
    ``head`` names the first two columns."""
    from pathrl.analysis.path_metrics import difference_interval, format_interval, holds

    head = [*head] + [m[1] for m in metrics]
    lines = ["| " + " | ".join(head) + " |", "|" + "---|" * len(head)]
    for title, a, b in pairs:
        ra, rb = _runs(a, results), _runs(b, results if results_b is None else results_b)
        if not ra or not rb:
            continue
        txt = []
        for _, _, fn, fmt in metrics:
            iv = difference_interval([fn(r) for r in ra], [fn(r) for r in rb])
            txt.append(format_interval(iv, fmt) + (f" **{mark}**" if holds(iv) else ""))
        lines.append(f"| {title} | {len(ra)} vs {len(rb)} | " + " | ".join(txt) + " |")
    return "\n".join(lines)


def exit_trap_contrasts(cells) -> list[tuple[str, Cell, Cell]]:
    """Each cell against the earlier setting (terminate, gamma 0.99, line at the edge) of its
    algorithm and preset, Spinning Up against SB3's defaults in the same cell, and PPO against
    DDPG in the same cell (Fig. 3's order: does any factor of the grid put PPO above DDPG?)."""
    by = {(c.algo, c.preset, c.on_leave, c.gamma, c.warmup_path): c for c in cells}
    pairs = []
    for c in cells:
        base = by.get((c.algo, c.preset, "terminate", 0.99, "line_edge"))
        if base is not None and c is not base:
            what = [f"{c.on_leave}" if c.on_leave != "terminate" else "",
                    f"gamma {c.gamma:g}" if c.gamma != 0.99 else "",
                    "the moved line" if c.warmup_path != "line_edge" else ""]
            pairs.append((f"{c.algo.upper()} {PRESET_NAMES[c.preset]}: {' + '.join(w for w in what if w)} "
                          "vs terminate, gamma 0.99", c, base))
    for c in cells:
        other = by.get((c.algo, "path_following", c.on_leave, c.gamma, c.warmup_path))
        if c.preset == "spinning_up" and other is not None:
            pairs.append((f"{c.algo.upper()} {c.on_leave}, gamma {c.gamma:g}: Spinning Up vs SB3 defaults", c, other))
    for c in cells:
        ddpg = by.get(("ddpg", c.preset, c.on_leave, c.gamma, c.warmup_path))
        if c.algo == "ppo" and ddpg is not None:
            pairs.append((f"{PRESET_NAMES[c.preset]}, {c.on_leave}, gamma {c.gamma:g}: PPO vs DDPG", c, ddpg))
    return pairs


__all__ = ["ABLATIONS", "Cell", "make_jobs", "run", "settings", "exit_trap_cells"]


# ---------------------------------------------------------------- figures and report


def _curves(cells, results: dict, key: str) -> dict:
    out = {}
    for c in cells:
        runs = _runs(c, results)
        if runs:
            n = min(len(r[key]) for r in runs)
            out[c.label] = np.stack([_curve(r, key)[:n] for r in runs])
    return out


def plot_curves(panels, results: dict, path=None, warmup_epochs=None, eq9: bool = False):
    """Fig. 3-style curves (training episodes, top; deterministic policy, bottom), one column per
    ``(title, cells)`` panel, with the ``10 + pi`` peak. ``eq9``: Eq. 9's reward without the exit
    penalty (the paper's curve), else the reward the agent was given. Saved to ``path`` and
    closed if given; else returned (None when no panel has a run)."""
    import matplotlib.pyplot as plt

    from pathrl.analysis.path_metrics import plot_reward_curves

    panels = [(t, cs) for t, cs in panels if any(_runs(c, results) for c in cs)]
    if not panels:
        return None
    fig, axes = plt.subplots(2, len(panels), figsize=(7 * len(panels), 8.4), squeeze=False)
    keys = (("epoch_eq9_reward_per_step", "training episodes, Eq. 9 without the exit penalty"),
            ("epoch_det_eq9_reward_per_step", "deterministic policy, Eq. 9 without the exit penalty")) if eq9 else \
        (("epoch_reward_per_step", "training episodes"), ("epoch_det_reward_per_step", "deterministic policy"))
    for (key, what), row in zip(keys, axes):
        for ax, (title, cs) in zip(row, panels):
            plot_reward_curves(_curves(cs, results, key), warmup_epochs, 0.3, ax=ax, title=f"{title}: {what}",
                               xlabel=f"epoch ({EPOCH} env steps)")
    fig.tight_layout()
    plt.close(fig)  # shown where it is displayed (a notebook's inline backend would show it twice)
    if path is None:
        return fig
    fig.savefig(path, dpi=100, bbox_inches="tight")
    return None


def committed_runs(name: str, folder=None) -> tuple[list[Cell], dict]:
    """The committed runs of ablation ``name`` at its full budget, whatever the budget mode (quick
    mode's jobs have other names): ``(cells, {job name: result})``, finished jobs only, from
    ``results/path_following/ablations/NAME`` (or ``folder``); nothing is trained."""
    from pathrl.experiments.runner import load_result
    from pathrl.resources import results_dir

    folder = Path(results_dir(f"path-following/ablations/{name}") if folder is None else folder)
    a = ABLATIONS[name]
    s = dict(steps_per_epoch=EPOCH, seeds=a["seeds"], n_eval_random=a["n_eval_random"], n_eval_star=a["n_eval_star"])
    cells = a["cells"]()
    jobs = make_jobs(name, s, cells)
    done = {j.name: r for j in jobs if (r := load_result(folder, j.name)) is not None}
    if a.get("shares"):  # and the same jobs finished by the ablations it shares runs with
        done.update(shared_runs(name, with_backends([j for j in jobs if j.name not in done], folder, fused=True),
                                folder))
    return cells, done


#: The curriculum's numbers besides the evaluation on random polylines: the training curve once every
#: run trains on random polylines (epochs 16-50: after the curriculum's switch, and the same epochs of
#: a run without it), the deterministic policy's last 5 epochs, and the star (Fig. 5), the harder test.
CURRICULUM_METRICS = [
    ("after_rps", "reward/step, epochs 16-50 (train, random polylines)",
     lambda r: _nanmean(_curve(r, "epoch_reward_per_step")[WARMUP_EPOCHS:]), "{:.2f}"),
    ("det_end", "reward/step, last 5 epochs (deterministic)",
     lambda r: _nanmean(_curve(r, "epoch_det_reward_per_step")[-5:]), "{:.2f}"),
    ("star_completion", "completion rate (star)", _eval_metric("star", "completion_rate"), "{:.2f}"),
    ("star_cte", "mean CTE after reaching the path [m] (star)", _eval_metric("star", "mean_cte"), "{:.3f}"),
]


def curriculum_section(cells, results: dict) -> list[str]:
    """The curriculum ablation's tables (markdown lines): each cell's deterministic evaluation on
    random polylines, its training after the switch and its evaluation on the star
    (:data:`CURRICULUM_METRICS`), and with minus without the curriculum per algorithm, with its
    interval."""
    metrics = EVAL_METRICS[:3] + CURRICULUM_METRICS
    pairs = [(f"{cells[i].algo.upper()}: curriculum vs none", cells[i], cells[i + 1]) for i in (0, 2)]
    return ["## Evaluation (deterministic) and training after the switch", "", cell_table(cells, results, metrics)[0], "",
            "## With minus without the curriculum", "", contrast_table(pairs, results, metrics), ""]


def curriculum_panels(cells) -> list[tuple[str, list[Cell]]]:
    return [(a.upper(), [c for c in cells if c.algo == a]) for a in ("ddpg", "ppo")]


def committed_curriculum(folder=None) -> tuple:
    """The committed ``curriculum`` runs (its own and those it shares): ``(figure or None, the
    markdown lines of :func:`curriculum_section`)``; nothing is trained."""
    cells, done = committed_runs("curriculum", folder)
    fig = plot_curves(curriculum_panels(cells), done, None, WARMUP_EPOCHS)
    return fig, curriculum_section(cells, done) if done else []


def committed_figure3(folder=None) -> tuple:
    """The committed ``figure3`` runs as its report draws them: ``(figure or None, the lines of
    :func:`figure3_numbers`)``; nothing is trained."""
    cells, done = committed_runs("figure3", folder)
    fig = plot_curves([("Fig. 3 at the paper's settings", cells)], done, None, WARMUP_EPOCHS, eq9=True)
    return fig, figure3_numbers(done, cells) if done else []


def plot_cells(rows: list[dict], keys, path, title: str) -> None:
    """Each cell's mean and 95% interval for each metric in ``keys`` (``(key, label)``)."""
    import textwrap

    import matplotlib.pyplot as plt

    if not rows:
        return
    fig, axes = plt.subplots(1, len(keys), figsize=(5.5 * len(keys), 0.45 * len(rows) + 1.8), squeeze=False)
    y = np.arange(len(rows))[::-1]
    for ax, (key, label) in zip(axes[0], keys):
        m = np.array([r[key]["mean"] for r in rows])
        lo = np.array([r[key]["lo"] for r in rows])
        hi = np.array([r[key]["hi"] for r in rows])
        err = np.vstack([np.where(np.isfinite(lo), m - lo, 0), np.where(np.isfinite(hi), hi - m, 0)])
        ax.errorbar(m, y, xerr=err, fmt="o", capsize=3)
        ax.set_yticks(y, [f"{r['configuration']} (n={r[key]['n']})" for r in rows] if ax is axes[0][0] else [])
        ax.set_xlabel(textwrap.fill(label, 34))  # two lines rather than overlapping its neighbour's
        ax.grid(alpha=0.3)
        if key.startswith("warmup") or key.startswith("det"):
            ax.axvline(np.pi + 10, color="k", ls="--", lw=1)
        if key in ("left", "covered_last", "covered", "finished"):
            ax.set_xlim(-0.03, 1.03)
    fig.suptitle(title + " (mean over seeds, 95% bootstrap interval)", fontsize=10)
    fig.tight_layout()
    fig.savefig(path, dpi=100, bbox_inches="tight")
    plt.close(fig)


def figure3_numbers(results: dict, cells=None) -> list[str]:
    """The "must show" of Fig. 3: PPO's best warm-up epoch against 85% of ``10 + pi``, and the
    share of warm-up epochs in which PPO's mean curve is at or above DDPG's. ``cells``: the PPO and
    DDPG cells (default: :func:`ablation_cells` of ``"figure3"``, at this budget mode's epochs)."""
    from pathrl.analysis.path_metrics import PEAK_REWARD, difference_interval, format_interval

    ppo, ddpg = ablation_cells("figure3") if cells is None else cells
    out = ["Reward per step of Eq. 9 alone (the exit penalty, paid once when leaving, is left out, as the "
           "paper's reward has none)."]
    key = "epoch_eq9_reward_per_step"
    rp, rd = _runs(ppo, results), _runs(ddpg, results)
    for cell, runs in ((ppo, rp), (ddpg, rd)):
        if runs:
            c = np.stack([_warm(r, key) for r in runs])
            best = np.nanmax(np.nanmean(c, axis=0))
            out.append(f"- {cell.label}: best warm-up epoch of the mean curve {best:.2f} per step "
                       f"({best / PEAK_REWARD:.0%} of 10 + pi; within 15% needs {0.85 * PEAK_REWARD:.2f}), n={len(runs)}.")
    if rp and rd:
        mp = np.nanmean(np.stack([_warm(r, key) for r in rp]), axis=0)
        md = np.nanmean(np.stack([_warm(r, key) for r in rd]), axis=0)
        share = float(np.mean(mp >= md))
        iv = difference_interval([_nanmean(_warm(r, key)) for r in rp], [_nanmean(_warm(r, key)) for r in rd])
        out.append(f"- PPO's mean curve is at or above DDPG's in {share:.0%} of the warm-up epochs; warm-up mean "
                   f"reward per step, PPO minus DDPG: {format_interval(iv)}.")
    return out


def _fused_runs(out: Path) -> dict:
    """The finished exit-trap runs beside ``out`` (``out/../exit_trap``), which the backend
    check compares against."""
    results = run("exit_trap", out=Path(out).parent / "exit_trap", progress=False, report_only=True)
    return {k: r for k, r in results.items() if r is not None}


def backend_check_section(cells, sb3: dict, fused: dict) -> list[str]:
    """The backend check: for each :data:`CHECKED` cell, the fused runs of ``exit_trap`` against
    the SB3 runs of the same seeds, per warm-up and evaluation metric (difference of the means and
    its bootstrap interval; "differs" marks a difference whose interval excludes 0, i.e. the
    backends disagree); then the SB3 grid's first pass (seed 0 of every cell)."""
    metrics = [WARMUP_METRICS[1], TRAIN_LAST5] + [WARMUP_METRICS[i] for i in (3, 5, 6)] + EVAL_METRICS[:1]
    pairs = [(c.label, c, c) for c in cells if _key(c) in CHECKED]  # a cell's name is the same on both backends
    return ["## The fused backend against SB3, cell by cell", "",
            "Fused minus SB3, per metric: the difference of the means over seeds and its 95% bootstrap interval. "
            "The backends agree on a metric when the interval includes 0; a difference that holds is marked.", "",
            contrast_table(pairs, fused, metrics, results_b=sb3, mark="differs", head=("cell", "runs (fused vs SB3)")),
            "", "## SB3 runs (the checked cells at every seed, the others at seed 0)", "",
            cell_table(cells, sb3, WARMUP_METRICS)[0], ""]


def report(name: str, results: dict, out: Path, command: str, wall: float) -> str:
    """Write ``README.md`` (tables) and the figures of ablation ``name`` into ``out``; return the text."""
    import matplotlib

    matplotlib.use("Agg")
    from pathrl.experiments.runner import code_provenance

    cells = ablation_cells(name)
    done = {k: r for k, r in results.items() if r is not None}
    lines = [f"# Path-following ablation `{name}`", "", f"Command: `{command}`", "",
             f"Finished jobs: {len(done)} of {len(results)} (a rerun resumes the rest); wall time of this "
             f"invocation {wall:.0f} s; {sum(r.get('train_cpu_seconds', 0) for r in done.values()) / 60:.0f} CPU "
             "minutes of training in the finished jobs.", "",
             "Each cell: mean over its seeds, [95% percentile bootstrap interval over seeds], (n = runs; "
             "'undefined' counts runs without a value, e.g. no cross-track error because the robot never "
             "reached the path). A difference holds when its interval excludes 0.", ""]
    shared = collections.Counter(r["shared_from"] for r in done.values() if "shared_from" in r)
    if shared:
        lines += ["Read from the ablations that ran the same jobs (same arguments, same seeds), not trained again: "
                  + ", ".join(f"{n} runs from `../{other}/`" for other, n in sorted(shared.items())) + ".", ""]
    prov = code_provenance(done)
    if prov:
        lines += ["Code: " + "; ".join(f"{p['jobs']} jobs at {str(p['commit'])[:10]}{' (dirty)' if p['dirty'] else ''}"
                                      for p in prov), ""]
    if name == "exit_trap":
        table, rows = cell_table(cells, done, WARMUP_METRICS)
        lines += ["## The warm-up (15 epochs of 4000 steps on the fixed line)", "", table, "",
                  "## Changes from the earlier setting (terminate, gamma 0.99, the line at the edge)", "",
                  contrast_table(exit_trap_contrasts(cells), done, [WARMUP_METRICS[i] for i in (1, 3, 6)]), "",
                  "## Random polylines afterwards (deterministic; the policy saw only the line)", "",
                  cell_table(cells, done, EVAL_METRICS[:3])[0], ""]
        panels = [(f"{a.upper()} {PRESET_NAMES[p]}", [c for c in cells if (c.algo, c.preset) == (a, p)])
                  for a in ("ppo", "ddpg") for p in ("spinning_up", "path_following")]
        plot_curves(panels, done, out / "curves.png")
        plot_cells(rows, [("covered_last", "line covered per episode, last warm-up epoch"),
                          ("left", "fraction of episodes ending by leaving")], out / "cells.png",
                   "Exit-trap ablation, warm-up")
        figs = ["curves.png", "cells.png"]
    elif name == "figure3":
        lines += ["## Fig. 3 at the paper's settings", ""] + figure3_numbers(done) + [""]
        table, _ = cell_table(cells, done, WARMUP_METRICS[:8])
        lines += [table, "", "## Evaluation (deterministic): random polylines", "",
                  cell_table(cells, done, EVAL_METRICS, classical=True)[0], ""]
        plot_curves([("Fig. 3: Spinning Up preset, PPO and DDPG", cells)], done, out / "figure3.png", WARMUP_EPOCHS,
                    eq9=True)
        figs = ["figure3.png"]
    elif name == "rotation":
        spin_train = ("spin_train", "spinning steps (train, all epochs)",
                      lambda r: _episode_weighted(r, "spin_fraction", slice(None)), "{:.3f}")
        turns_train = ("turns_train", "full turns per training episode",
                       lambda r: _episode_weighted(r, "turns", slice(None)), "{:.1f}")
        metrics = [spin_train, turns_train] + EVAL_METRICS
        eq9, without, progress = cells
        lines += ["## Eq. 9, without its rotation term, and with a progress term", "",
                  cell_table(cells, done, metrics, classical=True)[0],
                  "", "## Each variant minus Eq. 9", "",
                  contrast_table([("no rotation term vs Eq. 9", without, eq9),
                                  (f"progress term {PROGRESS_REWARD:g} vs Eq. 9", progress, eq9)], done, metrics), ""]
        plot_curves([("Rotation term", cells)], done, out / "curves.png")
        figs = ["curves.png"]
    elif name == "ppo_update":
        metrics = [WARMUP_METRICS[i] for i in (1, 3, 4, 5)] + EVAL_METRICS[:1]
        table, rows = cell_table(cells, done, metrics)
        lines += ["## Spinning Up's PPO against SB3's defaults, one setting at a time (clamp, gamma 0.99)", "", table,
                  "", "## Each change against the preset it starts from", "",
                  contrast_table(ppo_update_contrasts(cells), done, metrics), ""]
        plot_cells(rows, [("eq9_rps", "Eq. 9 reward per step, warm-up (train)"),
                          ("det_last5", "reward per step, last 5 warm-up epochs (deterministic)")],
                   out / "cells.png", "Spinning Up's PPO against SB3's defaults")
        figs = ["cells.png"]
    elif name == "backend_check":
        lines += backend_check_section(cells, done, _fused_runs(out))
        figs = []
    else:  # curriculum
        lines += curriculum_section(cells, done)
        plot_curves(curriculum_panels(cells), done, out / "curves.png", WARMUP_EPOCHS)
        figs = ["curves.png"]
    lines += ["Figures: " + ", ".join(f"`{f}`" for f in figs if (out / f).exists()) + ". Interpretation: "
              "`results/path_following/NOTES.md` (by hand)."]
    text = "\n".join(lines) + "\n"
    (out / "README.md").write_text(text)
    return text


def reproduce(name: str, seeds=None, jobs: int = 1, quick=None, out=None, cells=None,
              report_only: bool = False) -> dict:
    """``pathrl reproduce path-following --ablation NAME``: run (or resume) the ablation's jobs,
    then write its README and figures (``report_only``: of the finished jobs, running none).
    ``out`` defaults to ``results/path_following/ablations/NAME``
    (``results/path_following-quick/ablations/NAME`` in quick mode)."""
    import shlex
    import time

    from pathrl.config import quick_mode
    from pathrl.experiments.path_following import quick_env

    if name not in ABLATIONS:
        raise ValueError(f"ablation must be one of {sorted(ABLATIONS)}, got {name!r}")
    t0 = time.perf_counter()
    with quick_env(quick):
        is_quick = quick_mode()
        base = Path("results/path_following-quick/ablations" if is_quick else OUT)
        target = Path(base / name if out is None else out)
        target.mkdir(parents=True, exist_ok=True)
        results = run(name, seeds=seeds, jobs=jobs, out=target, cells=cells, report_only=report_only)
        args = ["pathrl", "reproduce", "path-following", "--ablation", name] + (["--report-only"] if report_only else [])
        args += [a for flag, v in (("--seeds", seeds), ("--jobs", jobs if jobs != 1 else None)) if v is not None
                 for a in (flag, str(v))]
        args += (["--quick"] if quick else []) + (["--out", str(out)] if out is not None else [])
        command, wall = " ".join(shlex.quote(a) for a in args), time.perf_counter() - t0
        if report_only:  # keep the command and wall time of the run that made the runs, if its README says them
            command, wall = _last_run(target / "README.md") or (command, wall)
        text = report(name, results, target, command, wall)
    print(text)
    return results


def _last_run(readme: Path) -> tuple[str, float] | None:
    """The command and wall time that ``readme`` records for a run that trained (not a
    ``--report-only`` one), or None: a report rewritten from the committed runs keeps them."""
    import re

    try:
        text = readme.read_text()
    except OSError:
        return None
    command = re.search(r"^Command: `(.*)`$", text, re.MULTILINE)
    wall = re.search(r"wall time of this invocation (\d+) s", text)
    if command is None or wall is None or "--report-only" in command.group(1):
        return None
    return command.group(1), float(wall.group(1))
