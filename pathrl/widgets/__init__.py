"""ipywidgets panels for the notebooks.

Each panel is a thin face over a plain function of the library that returns numbers and a
matplotlib figure; the tests call those functions, and the notebooks run headless (nbval) with
no widget front end. One module per course unit.
"""

from __future__ import annotations


def panel(fn, **controls):
    """An ``ipywidgets.interactive`` panel over ``fn``: ``controls`` maps each argument of ``fn``
    to a widget (or an abbreviation such as ``(0.5, 0.999, 0.001)``), as ``interactive`` takes.
    ipywidgets is imported only here, so the library works without it."""
    import ipywidgets as widgets

    return widgets.interactive(fn, **controls)
