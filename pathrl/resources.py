"""Where pathrl's files are: the checkout, the results of the reproductions, the course materials.

The one place that knows. In a checkout of the repository (an editable install, or ``PYTHONPATH``
pointing at it) the results and the course materials sit beside the package: ``results/``,
``notebooks/``, ``solutions/``, ``exercises/``. Installed from a wheel, only the package is
there: the results folder is then ``$PATHRL_RESULTS`` if set, else ``results/`` in the current
folder, which is where ``pathrl reproduce`` writes by default, so the two always agree.
``PATHRL_RESULTS`` (or ``pathrl reproduce --results DIR``) also overrides the checkout's.
"""

from __future__ import annotations

import os
from pathlib import Path

#: The folder of the imported package, ``pathrl/`` (in a checkout or in site-packages).
PACKAGE = Path(__file__).resolve().parent

#: The environment variable naming the results folder.
ENV_VAR = "PATHRL_RESULTS"

#: Where the course lives (its notebooks, exercises and committed results).
REPOSITORY = "the pathrl repository"

#: The name of each experiment's folder under the results folder.
EXPERIMENTS = {"exploration": "exploration", "path-following": "path_following", "path_following": "path_following"}


def checkout() -> Path | None:
    """The root of the checkout holding the imported ``pathrl``, or None (installed from a wheel).

    A checkout is recognised by its ``pyproject.toml`` naming the project ``pathrl`` beside the
    package folder."""
    root = PACKAGE.parent
    try:
        text = (root / "pyproject.toml").read_text(encoding="utf-8")
    except OSError:
        return None
    return root if 'name = "pathrl"' in text else None


def relative_to_cwd(path) -> Path:
    """``path`` relative to the current folder when it is inside it (shorter in messages and in
    the command lines the reproductions record), else as it is."""
    path = Path(path)
    try:
        return path.relative_to(Path.cwd())
    except ValueError:
        return path


def results_root(root=None) -> Path:
    """The results folder: ``root`` if given, else ``$PATHRL_RESULTS``, else ``results/`` of the
    checkout, else ``results/`` in the current folder (installed from a wheel)."""
    if root is not None:
        return Path(root)
    if os.environ.get(ENV_VAR):
        return Path(os.environ[ENV_VAR])
    repo = checkout()
    return relative_to_cwd(repo / "results") if repo is not None else Path("results")


def results_dir(experiment: str, quick: bool = False, root=None) -> Path:
    """The folder of one experiment's results, ``<results>/<experiment>`` (``-quick`` in quick
    mode), where ``pathrl reproduce`` writes by default and the loaders read.

    ``experiment`` is ``"exploration"`` or ``"path-following"`` (or ``"path_following"``); a
    sub-folder such as ``"exploration/pps_trace"`` is taken as it is."""
    if not isinstance(experiment, str) or not experiment:
        raise ValueError(f"experiment must be one of {sorted(EXPERIMENTS)}, got {experiment!r}")
    head, _, rest = experiment.partition("/")
    if head not in EXPERIMENTS:
        raise ValueError(f"experiment must be one of {sorted(EXPERIMENTS)}, got {experiment!r}")
    name = EXPERIMENTS[head] + ("-quick" if quick else "")
    return results_root(root) / name / rest if rest else results_root(root) / name


def missing_results(folder, what: str, command: str) -> str:
    """One line saying that ``what`` is not in ``folder`` and how to get it: run ``command``, point
    ``$PATHRL_RESULTS`` at a results folder, or clone the repository (which holds the committed
    results)."""
    where = "" if checkout() is not None else f", set {ENV_VAR} to a results folder, or clone {REPOSITORY}"
    return f"no {what} in {folder}: run `{command}`{where}"


def course_dir(name: str) -> Path:
    """A folder of the course materials in the checkout (``"notebooks"``, ``"solutions"``,
    ``"exercises"``). Raises FileNotFoundError, with what to do, when there is no checkout."""
    repo = checkout()
    if repo is None or not (repo / name).is_dir():
        raise FileNotFoundError(
            f"the course's {name}/ folder is not installed with the package: clone {REPOSITORY} for it"
        )
    return repo / name
