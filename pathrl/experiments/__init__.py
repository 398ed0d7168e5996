"""Experiments: one module per paper, run as jobs by :mod:`pathrl.experiments.runner`."""
