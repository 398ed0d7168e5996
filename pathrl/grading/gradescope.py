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


def limits_text() -> str:
    """The time limits of a grading run, in a sentence (they appear in every results.json)."""
    from pathrl.grading import grader

    return (f"Limits: {grader.CELL_TIMEOUT:g} s per cell and {grader.BUDGET:g} s for all the cells; then "
            f"{grader.CHECK_TIMEOUT:g} s per question (CPU time, shared by its cases) and {grader.PROBE_BUDGET:g} s for "
            "all the questions, a budget of their own (slow cells do not use it up).")


def results_json(reports, missing: str = "", note: str = "") -> dict:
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
    output = "\n\n".join([*(r.summary() for r in kept), *notes, *([missing] if missing else []), limits_text(),
                          *([note] if note else [])])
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


#: The unprivileged user setup.sh creates for the submissions' kernels.
STUDENT_USER = "pathrl-student"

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
# the unprivileged user the submissions' kernels run as (the grader drops to it from root)
id -u {STUDENT_USER} >/dev/null 2>&1 || useradd --system --no-create-home --shell /usr/sbin/nologin {STUDENT_USER}
chmod -R go-w /opt/pathrl /autograder/source
/opt/pathrl/bin/pathrl --help > /dev/null
"""

RUN_AUTOGRADER = """#!/usr/bin/env bash
# Gradescope runs this for every submission; the student's files are in /autograder/submission.
# Only a results.json that the grader itself wrote is ever put in place (atomically); if the grader
# fails for any reason, a valid results.json saying so is written instead.
set -uo pipefail
AG=${{AUTOGRADER_ROOT:-/autograder}}
BIN=${{PATHRL_BIN:-/opt/pathrl/bin}}
RESULTS=$AG/results/results.json
mkdir -p "$AG/results"
rm -f "$RESULTS"
OUT=$(mktemp -d /tmp/pathrl-results-XXXXXX)   # root-only (0700): the submission cannot reach it
chmod 700 "$OUT"
export PATHRL_QUICK=1 OMP_NUM_THREADS=1 MPLBACKEND=Agg
if id -u {student} >/dev/null 2>&1; then export PATHRL_GRADE_USER={student}; fi
cd "$OUT"
timeout -k 10 {seconds} "$BIN/pathrl" grade "$AG/submission" --unit {unit} \\
    --results "$OUT/results.json" --gradebook "$OUT/gradebook.csv"
code=$?
if [ "$code" -eq 0 ] && "$BIN/python" -m pathrl.grading.gradescope --check "$OUT/results.json"; then
  cp "$OUT/results.json" "$RESULTS.tmp" && mv -f "$RESULTS.tmp" "$RESULTS"
else
  "$BIN/python" -m pathrl.grading.gradescope --failed "$RESULTS" --why "the grader exited with code $code" \\
  || printf '%s' '{{"score": 0, "tests": [], "output": "Grading failed; please tell the course staff."}}' > "$RESULTS"
fi
rm -rf "$OUT"
exit 0
"""
#: How long run_autograder lets the grader run before it stops it and reports a failure.
RUN_SECONDS = 900


def failed_results(why: str) -> dict:
    """A valid results.json saying that grading failed (never a score the grader did not compute)."""
    return {"score": 0, "tests": [], "visibility": "visible", "stdout_visibility": "hidden",
            "output": f"Grading failed ({why[:300]}); no score was given. Please tell the course staff."}


def check_results(path) -> bool:
    """Whether ``path`` holds a results.json Gradescope can read (a number score, a list of tests)."""
    try:
        data = json.loads(Path(path).read_text(encoding="utf-8"))
    except (OSError, ValueError):
        return False
    return (isinstance(data, dict) and type(data.get("score")) in (int, float) and isinstance(data.get("tests"), list)
            and all(isinstance(t, dict) and type(t.get("score")) in (int, float) for t in data["tests"]))


def _package_files(root: Path):
    """``(bytes, name in the zip)`` of pathrl's source: ``root`` is the checkout, or the folder
    holding the installed package (a wheel), whose pyproject.toml is rebuilt from its metadata."""
    pyproject = root / "pyproject.toml"
    yield (pyproject.read_bytes() if pyproject.is_file() else _installed_pyproject().encode()), "pathrl-src/pyproject.toml"
    if (root / "README.md").exists():
        yield (root / "README.md").read_bytes(), "pathrl-src/README.md"
    for p in sorted((root / "pathrl").rglob("*")):
        if p.is_file() and "__pycache__" not in p.parts and p.suffix in (".py", ".json", ".txt", ".typed"):
            yield p.read_bytes(), "pathrl-src/" + p.relative_to(root).as_posix()


def _installed_pyproject() -> str:
    """A pyproject.toml for the installed pathrl (no checkout): its name, version and
    dependencies from the installed metadata, and its command."""
    from importlib.metadata import metadata, requires

    deps = [r for r in requires("pathrl") or [] if "extra ==" not in r]
    return (
        '[build-system]\nrequires = ["setuptools>=77"]\nbuild-backend = "setuptools.build_meta"\n\n'
        f'[project]\nname = "pathrl"\nversion = "{metadata("pathrl")["Version"]}"\n'
        'requires-python = ">=3.10"\nlicense = "MIT"\n'
        f"dependencies = {json.dumps(deps)}\n\n"
        '[project.scripts]\npathrl = "pathrl.cli:main"\n\n'
        '[tool.setuptools.packages.find]\ninclude = ["pathrl*"]\n'
    )


def _add(z: zipfile.ZipFile, name: str, data: bytes, executable: bool = False) -> None:
    info = zipfile.ZipInfo(name, date_time=(2024, 1, 1, 0, 0, 0))
    info.external_attr = (0o100755 if executable else 0o100644) << 16
    info.compress_type = zipfile.ZIP_DEFLATED
    z.writestr(info, data)


def build_autograder(out_zip="autograder.zip", unit: str | None = None) -> str:
    """Write Gradescope's autograder zip for one unit (one Gradescope assignment) and return its path.

    The zip holds ``setup.sh`` (installs CPU ``torch==2.13.0`` first, then pathrl from the source
    packed beside it, and creates the unprivileged ``pathrl-student`` user), ``run_autograder``
    (runs ``pathrl grade --unit UNIT`` on the submission folder: only that unit's notebook is
    graded, by name or as the one notebook present, and any other is ignored with a message) and
    ``pathrl-src/``. ``unit`` (e.g. ``"01_bellman"``) is required.
    """
    if unit not in UNITS:
        raise ValueError(f"unit must be one of {', '.join(sorted(UNITS))} (one autograder per unit), got {unit!r}")
    from pathrl.resources import PACKAGE, checkout

    root = checkout() or PACKAGE.parent  # the checkout, or the folder of the installed package
    out = Path(out_zip)
    out.parent.mkdir(parents=True, exist_ok=True)
    with zipfile.ZipFile(out, "w") as z:
        _add(z, "setup.sh", SETUP_SH.encode(), executable=True)
        _add(z, "run_autograder", RUN_AUTOGRADER.format(unit=unit, student=STUDENT_USER, seconds=RUN_SECONDS).encode(), executable=True)
        for data, name in _package_files(root):
            _add(z, name, data)
    return str(out)


def main(argv=None) -> int:
    """``python -m pathrl.grading.gradescope --check PATH`` or ``--failed PATH --why TEXT`` (used by
    run_autograder)."""
    import argparse

    ap = argparse.ArgumentParser(prog="python -m pathrl.grading.gradescope")
    ap.add_argument("--check", default=None)
    ap.add_argument("--failed", default=None)
    ap.add_argument("--why", default="unknown")
    args = ap.parse_args(argv)
    if args.check:
        return 0 if check_results(args.check) else 1
    if args.failed:
        write_results(failed_results(args.why), args.failed)
        return 0
    return 2


if __name__ == "__main__":
    raise SystemExit(main())
