"""Test-wide settings: quick mode, one thread, a headless matplotlib."""

import os

os.environ.setdefault("PATHRL_QUICK", "1")
os.environ.setdefault("OMP_NUM_THREADS", "1")
os.environ.setdefault("MPLBACKEND", "Agg")
