"""Grading: exercise generation from solutions, per-question checks, the autograder."""
