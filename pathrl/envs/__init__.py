"""The course's gymnasium environments, registered as ``pathrl/<Name>-v0``."""

from gymnasium.envs.registration import register, registry

from pathrl.envs.double_integrator import DoubleIntegratorEnv, dynamics
from pathrl.envs.paths import Path, PathTracker, fixed_line, random_polyline, star
from pathrl.envs.pid_path import UnicyclePIDEnv
from pathrl.envs.unicycle import UnicyclePathEnv

ENV_IDS = {
    "pathrl/DoubleIntegrator-v0": "pathrl.envs.double_integrator:DoubleIntegratorEnv",
    "pathrl/UnicyclePath-v0": "pathrl.envs.unicycle:UnicyclePathEnv",
    "pathrl/UnicyclePID-v0": "pathrl.envs.pid_path:UnicyclePIDEnv",
}

for _id, _entry in ENV_IDS.items():
    if _id not in registry:
        register(id=_id, entry_point=_entry)

__all__ = [
    "ENV_IDS",
    "DoubleIntegratorEnv",
    "UnicyclePathEnv",
    "UnicyclePIDEnv",
    "Path",
    "PathTracker",
    "dynamics",
    "fixed_line",
    "random_polyline",
    "star",
]
