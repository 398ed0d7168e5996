"""pathrl: reinforcement learning for control and path following, a notebook-first course.

Importing the package registers the environments ``pathrl/DoubleIntegrator-v0``,
``pathrl/UnicyclePath-v0`` and ``pathrl/UnicyclePID-v0`` with gymnasium.
"""

import os as _os

# One BLAS/OpenMP thread: dlqr is 35x faster here with it, and small torch nets much faster.
# Only takes effect if set before NumPy loads, hence here; pathrl.config.single_thread does torch.
_os.environ.setdefault("OMP_NUM_THREADS", "1")

from pathrl import envs  # noqa: E402  (registers the envs)
from pathrl.config import budget, quick_mode  # noqa: E402

__version__ = "0.1.0"
__all__ = ["envs", "budget", "quick_mode", "__version__"]
