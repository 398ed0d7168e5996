"""Gradescope: the results.json it reads, and the autograder zip it takes.

Gradescope runs ``setup.sh`` once to build the image, then ``run_autograder`` for each submission
with the student's files in ``/autograder/submission``; it reads ``/autograder/results/results.json``:
the total ``score``, and per test its ``name``, ``score``, ``max_score``, ``output`` and
``visibility``. See Gradescope's "Autograder specifications".
"""

from __future__ import annotations

import json
import os
import zipfile
from pathlib import Path

from pathrl.grading.checks import UNITS

MAX_TEST_OUTPUT = 4000
MAX_OUTPUT = 8000
#: The only torch the course installs: CPU wheels, from PyTorch's CPU index.
TORCH = "torch==2.13.0"
TORCH_INDEX = "https://download.pytorch.org/whl/cpu"


def _cap(text: str, limit: int) -> str:
    return text if len(text) <= limit else text[: limit - 40] + f"\n... ({len(text) - limit + 40} characters cut)"


def results_json(reports, missing: str = "") -> dict:
    """Gradescope's results for the graded notebooks (usually one per submission).

    When several notebooks of the same unit were submitted, the best-scoring one counts and the
    output says so.
    """
    best: dict[str, object] = {}
    notes = []
    for r in reports:
        key = r.unit or r.notebook
        if key in best and best[key].score >= r.score:
            notes.append(f"{r.notebook} was also graded ({r.score:.3g} points) but {best[key].notebook} scored higher.")
            continue
        if key in best:
            notes.append(f"{best[key].notebook} was also graded ({best[key].score:.3g} points) but {r.notebook} scored higher.")
        best[key] = r
    kept = list(best.values())
    tests = []
    for r in kept:
        for res in r.results:
            tests.append(
                {
                    "name": res.question.name,
                    "score": round(res.score, 4),
                    "max_score": res.max_score,
                    "status": "passed" if res.score >= res.max_score else "failed",
                    "output": _cap(res.output, MAX_TEST_OUTPUT),
                    "visibility": "visible",
                }
            )
    output = "\n\n".join([*(r.summary() for r in kept), *notes, *([missing] if missing else [])])
    return {
        "score": round(sum(r.score for r in kept), 4),
        "execution_time": round(sum(r.seconds for r in reports), 1),
        "output": _cap(output, MAX_OUTPUT),
        "visibility": "visible",
        "stdout_visibility": "hidden",
        "tests": tests,
    }


def write_results(data: dict, path) -> Path:
    """Write ``data`` to ``path`` atomically (a partial file is never left behind)."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_name(f".{path.name}.{os.getpid()}.tmp")
    tmp.write_text(json.dumps(data, indent=1, allow_nan=False), encoding="utf-8")
    os.replace(tmp, path)
    return path


SETUP_SH = f"""#!/usr/bin/env bash
# Gradescope runs this once, as root, to build the autograder image.
set -euo pipefail
export DEBIAN_FRONTEND=noninteractive
apt-get update -q
apt-get install -y -q python3 python3-venv python3-pip
python3 -m venv /opt/pathrl
/opt/pathrl/bin/python -m pip install --quiet --upgrade pip
# CPU torch first: a bare torch requirement would pull a CUDA build of several GB.
/opt/pathrl/bin/python -m pip install --quiet "{TORCH}" --index-url {TORCH_INDEX}
/opt/pathrl/bin/python -m pip install --quiet /autograder/source/pathrl-src
/opt/pathrl/bin/pathrl --help > /dev/null
"""

RUN_AUTOGRADER = """#!/usr/bin/env bash
# Gradescope runs this for every submission; the student's files are in /autograder/submission.
set -uo pipefail
mkdir -p /autograder/results
export PATHRL_QUICK=1 OMP_NUM_THREADS=1 MPLBACKEND=Agg
{unit_line}cd /tmp
/opt/pathrl/bin/pathrl grade /autograder/submission \\
    --results /autograder/results/results.json --gradebook /tmp/pathrl-gradebook.csv
if [ ! -s /autograder/results/results.json ]; then
  /opt/pathrl/bin/python - <<'EOF'
import json
json.dump({{"score": 0, "tests": [], "output": "The autograder failed before it wrote any results. "
           "Please tell the course staff."}}, open("/autograder/results/results.json", "w"))
EOF
fi
exit 0
"""


def _package_files(root: Path):
    yield root / "pyproject.toml", "pathrl-src/pyproject.toml"
    if (root / "README.md").exists():
        yield root / "README.md", "pathrl-src/README.md"
    for p in sorted((root / "pathrl").rglob("*")):
        if p.is_file() and "__pycache__" not in p.parts and p.suffix in (".py", ".json", ".txt", ".typed"):
            yield p, "pathrl-src/" + p.relative_to(root).as_posix()


def _add(z: zipfile.ZipFile, name: str, data: bytes, executable: bool = False) -> None:
    info = zipfile.ZipInfo(name, date_time=(2024, 1, 1, 0, 0, 0))
    info.external_attr = (0o100755 if executable else 0o100644) << 16
    info.compress_type = zipfile.ZIP_DEFLATED
    z.writestr(info, data)


def build_autograder(out_zip="autograder.zip", unit: str | None = None) -> str:
    """Write Gradescope's autograder zip and return its path.

    The zip holds ``setup.sh`` (installs CPU ``torch==2.13.0`` first, then pathrl from the source
    packed beside it), ``run_autograder`` (runs ``pathrl grade`` on the submission folder, writing
    ``/autograder/results/results.json``) and ``pathrl-src/``. With ``unit`` (e.g. ``"01_bellman"``)
    every submission is graded as that exercise, whatever its file is called; without it, the unit
    comes from each notebook's metadata or file name.
    """
    if unit is not None and unit not in UNITS:
        raise ValueError(f"unit must be one of {sorted(UNITS)} or None, got {unit!r}")
    root = Path(__file__).resolve().parents[2]
    if not (root / "pyproject.toml").exists():
        raise ValueError(f"build_autograder needs pathrl's source tree (pyproject.toml), not found in {root}")
    out = Path(out_zip)
    out.parent.mkdir(parents=True, exist_ok=True)
    unit_line = f"export PATHRL_GRADE_UNIT={unit}\n" if unit else ""
    with zipfile.ZipFile(out, "w") as z:
        _add(z, "setup.sh", SETUP_SH.encode(), executable=True)
        _add(z, "run_autograder", RUN_AUTOGRADER.format(unit_line=unit_line).encode(), executable=True)
        for path, name in _package_files(root):
            _add(z, name, path.read_bytes())
    return str(out)
