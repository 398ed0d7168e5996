"""Curriculum learning for path following (Section III.C of the path-following paper).

"We perform curriculum learning by having the agent first learn to follow a fixed path for some n
epochs, before we change the paths to be composed of randomly generated lines." Fig. 3 uses
``n = 15``.

An *epoch* is ``steps_per_epoch`` env steps (counted over all envs of the VecEnv, as SB3's
``num_timesteps``), as in Spinning Up, which the authors used. :class:`PathCurriculum` switches
the path sampler of every env with ``VecEnv.env_method("set_path_sampler", ...)`` once
``warmup_epochs * steps_per_epoch`` steps are done. The sampler applies at the next reset, so an
episode running at the switch finishes on its path.

SB3 resets the envs before any callback runs, so build the training env with the warm-up path
(``path="line"``) to make the very first episode a warm-up one too; the callback sets it again
at the start of training.
"""

from __future__ import annotations

from stable_baselines3.common.callbacks import BaseCallback

from pathrl._checks import check_int

#: Warm-up epochs of the paper's Fig. 3.
PAPER_WARMUP_EPOCHS = 15


class PathCurriculum(BaseCallback):
    """A fixed path for the first ``warmup_epochs`` epochs, then ``path`` (random polylines).

    ``warmup_path`` and ``path`` are anything ``set_path_sampler`` takes; use names (``"line"``,
    ``"random"``, ``"star"``) with subprocess VecEnvs, since they must be pickled. ``switch_step``
    is the env step of the switch (None before it). With ``warmup_epochs=0`` the callback sets
    ``path`` at the start and never switches: training without a curriculum.
    """

    def __init__(
        self,
        steps_per_epoch: int,
        warmup_epochs: int = PAPER_WARMUP_EPOCHS,
        warmup_path="line",
        path="random",
        verbose: int = 0,
    ):
        super().__init__(verbose)
        self.steps_per_epoch = check_int("steps_per_epoch", steps_per_epoch, low=1)
        self.warmup_epochs = check_int("warmup_epochs", warmup_epochs, low=0)
        self.warmup_path = warmup_path
        self.path = path
        self.switch_step: int | None = None

    @property
    def warmup_steps(self) -> int:
        return self.warmup_epochs * self.steps_per_epoch

    @property
    def in_warmup(self) -> bool:
        return self.switch_step is None and self.warmup_epochs > 0

    def _on_training_start(self) -> None:
        if self.switch_step is not None:
            return  # a later learn() call: the switch is already done
        if self.num_timesteps >= self.warmup_steps:
            self._switch()
        else:
            self.training_env.env_method("set_path_sampler", self.warmup_path)

    def _switch(self) -> None:
        self.training_env.env_method("set_path_sampler", self.path)
        self.switch_step = int(self.num_timesteps)
        if self.verbose:
            print(f"curriculum: paths switched to {self.path!r} at step {self.switch_step}")

    def _on_step(self) -> bool:
        if self.switch_step is None and self.num_timesteps >= self.warmup_steps:
            self._switch()
        return True
