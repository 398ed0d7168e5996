"""The committed results of ``pathrl reproduce path-following``, found by what they are.

The runner (:mod:`pathrl.experiments.runner`) names each job's files after its budget, so a
notebook running in quick mode cannot rebuild the full-budget names from
:func:`pathrl.experiments.path_following.settings`. :func:`find_runs` reads the ``*.json`` files
of a results folder instead and returns the runs of one configuration (algorithm, env,
curriculum) at the largest budget found there, arrays included; :func:`find_classical` does the
same for the classical trackers' jobs. Nothing is trained or written here.
"""

from __future__ import annotations

import json
from pathlib import Path

from pathrl.experiments.runner import load_result

#: Where ``pathrl reproduce path-following`` writes by default, inside the repository.
RESULTS_DIR = Path(__file__).resolve().parents[2] / "results" / "path_following"


def _records(folder) -> list[tuple[str, dict]]:
    folder = Path(RESULTS_DIR if folder is None else folder)
    out = []
    for f in sorted(folder.glob("*.json")):
        try:
            rec = json.loads(f.read_text())
        except (OSError, ValueError):
            continue
        if isinstance(rec, dict) and "env" in rec:
            out.append((f.stem, rec))
    return out


def find_runs(algo: str, env_key: str, curriculum: bool, folder=None) -> list[dict]:
    """The finished training runs of ``(algo, env_key, curriculum)`` in ``folder`` (default
    :data:`RESULTS_DIR`) with the largest ``train_steps`` there, sorted by seed; ``[]`` if none."""
    recs = [
        (name, r) for name, r in _records(folder)
        if not r.get("tracker") and (r.get("algo"), r.get("env"), r.get("curriculum")) == (algo, env_key, curriculum)
    ]
    if not recs:
        return []
    most = max(r.get("train_steps", 0) for _, r in recs)
    folder = Path(RESULTS_DIR if folder is None else folder)
    runs = [load_result(folder, name) for name, r in recs if r.get("train_steps", 0) == most]
    return sorted((r for r in runs if r is not None), key=lambda r: r.get("seed", 0))


def find_classical(env_key: str, folder=None) -> dict | None:
    """The classical tracker's evaluation job of ``env_key`` with the most evaluation episodes
    in ``folder`` (default :data:`RESULTS_DIR`), or None."""
    recs = [(name, r) for name, r in _records(folder) if r.get("tracker") and r.get("env") == env_key]
    if not recs:
        return None

    def n_eval(rec):
        return sum(rec.get(f"metrics_{k}", {}).get("n_episodes", 0) for k in ("random", "star"))

    name, _ = max(recs, key=lambda nr: n_eval(nr[1]))
    return load_result(Path(RESULTS_DIR if folder is None else folder), name)
