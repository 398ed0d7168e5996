"""Analysis: state-space coverage, evaluation protocols and plots."""
