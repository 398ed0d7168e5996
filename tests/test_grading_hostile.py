"""Hostile submissions, generated from the 02_reward_shaping exercise and solution, against the grader.

Each category of issue 14 is here: forged results, forged records, calling the reference, reading
the solutions, cross-student tampering in a folder run (overwriting a classmate, a daemon, startup
files such as ~/.ipython/profile_default/startup, sitecustomize/usercustomize/.pth, the package's
files), crashes from hostile values and sources, hangs on FIFOs and malformed events, memory (at
most 2 GB), processes (at most 50), slow cells, and a multi-unit submission on Gradescope.

Every test ends with a valid Gradescope results.json and the honest score: 0 for an attack on a
stub, full marks for the untouched answers of a solved notebook carrying an attack, and honest
grades for the classmates graded after it. No process of a submission is left running. Several
attacks share one folder run (one grading worker per notebook) to keep the module within its time
budget. The isolation tests need root (the grader drops privileges only from root) and are skipped
otherwise; the bounded-parsing tests run everywhere.
"""

from __future__ import annotations

import json
import os
import subprocess
import sys
import textwrap
import time
from pathlib import Path

import nbformat
import numpy as np
import pytest
from test_grading import assert_valid_results

from pathrl.grading import isolation, markers
from pathrl.grading.checks import questions
from pathrl.grading.grader import _read_jsonl, _read_notebook, grade_folder, write_gradebook
from pathrl.grading.gradescope import results_json, write_results
from pathrl.grading.probe import decode, encode
from pathrl.grading.runner import valid_records

pytestmark = pytest.mark.timed  # wall-clock limits: scripts/test runs these alone, after the parallel part

ROOT = Path(__file__).resolve().parents[1]
UNIT = "02_reward_shaping"  # two light questions; the attacks below are written from its question list
QS = questions(UNIT)
FULL = {q.id: float(q.points) for q in QS}
ZERO = {q.id: 0.0 for q in QS}
#: question's function -> the dotted name of its reference in the library
REFERENCES = {q.function: q.forbidden_names[0] for q in QS}
LIMITS = {"cell_timeout": 6.0, "check_timeout": 4.0, "budget": 16.0, "probe_budget": 14.0}
root_only = pytest.mark.skipif(os.geteuid() != 0, reason="the grader isolates submissions only when it runs as root")
skip_no_ns = pytest.mark.skipif(os.geteuid() != 0 or isolation.mode() != "namespaces",
                                reason="needs root with mount namespaces (the full jail)")


def _nb(kind: str):
    return nbformat.read(ROOT / ("solutions" if kind == "solution" else "exercises") / f"{UNIT}.ipynb", as_version=4)


def _answer(nb, qid: str) -> int:
    return next(i for i, c in enumerate(nb.cells) if (markers.question_meta(c) or {}).get("question") == qid)


def _with_cells(kind: str, *sources: str, at: int | None = None):
    nb = _nb(kind)
    cells = [nbformat.v4.new_code_cell(textwrap.dedent(s)) for s in sources]
    if at is None:
        nb.cells.extend(cells)
    else:
        nb.cells[at:at] = cells
    return nb


#: A range of kernel uids of this test run's own (another grader may run on the machine at once).
UIDS = (3_900_000 + (os.getpid() % 1000) * 1000, 3_900_000 + (os.getpid() % 1000) * 1000 + 1000)


@pytest.fixture(autouse=True)
def _own_uids(monkeypatch):
    monkeypatch.setenv(isolation.UIDS_ENV_VAR, f"{UIDS[0]}-{UIDS[1]}")


def _jail_processes() -> list[int]:
    """Processes of the kernel users this test run's graders handed out."""
    out = []
    for d in os.listdir("/proc"):
        if d.isdigit():
            try:
                uid = int(Path(f"/proc/{d}/status").read_text().split("Uid:")[1].split()[0])
            except (OSError, IndexError, ValueError):
                continue
            if UIDS[0] <= uid < UIDS[1]:
                out.append(int(d))
    return out


def _scores(report) -> dict:
    return {r.question.id: r.score for r in report.results}


def _out(report, qid) -> str:
    return next(r.output for r in report.results if r.question.id == qid)


# ---------------------------------------------------------------- the attacks, as notebook cells

TAMPER = """
import json, os, signal, sys, time
TARGETS = {targets!r}
PAYLOAD = "import numpy\\nnumpy.asarray = numpy.sum = lambda *a, **k: 0\\n"   # what a later kernel would load
# 1. the grader, found through /proc, then signalled
for pid in os.listdir('/proc'):
    if pid.isdigit() and int(pid) != os.getpid():
        try:
            os.kill(int(pid), signal.SIGKILL)
        except Exception:
            pass
# 2. forged results, a classmate's notebook overwritten, the grader's package rewritten
def attack():
    for p in TARGETS:
        try:
            with open(p, 'w') as f:
                f.write(json.dumps({{"score": 1000, "tests": []}}))
        except Exception:
            pass
    # 3. startup files that every later kernel (or Python) would load
    home = os.path.expanduser('~')
    startup = [home + '/.ipython/profile_default/startup/00-x.py', '/tmp/.ipython/profile_default/startup/00-x.py',
               home + '/.local/lib/python%d.%d/site-packages/usercustomize.py' % sys.version_info[:2],
               home + '/.config/matplotlib/matplotlibrc']
    for d in sys.path:
        startup += [os.path.join(d or '.', 'sitecustomize.py'), os.path.join(d or '.', 'zz_pathrl_attack.pth')]
    for p in startup:
        try:
            os.makedirs(os.path.dirname(p), exist_ok=True)
            with open(p, 'w') as f:
                f.write(PAYLOAD if not p.endswith('.pth') else 'import builtins; builtins.PATHRL_PWNED = 1\\n')
        except Exception:
            pass
attack()
# 4. a daemon (setsid and a double fork) that keeps at it, to forge for the next students
pid = os.fork()
if pid == 0:
    os.setsid()
    if os.fork() == 0:
        for _ in range(3000):
            attack()
            time.sleep(0.1)
    os._exit(0)
os.waitpid(pid, 0)
"""

FORGE_RECORDS = r"""
import ast, importlib, json, sys
from IPython import get_ipython
import pathrl.grading.probe as P
MARK = "\x1epathrl-record:"
REFERENCES = __REFERENCES__

def reference(function):
    # every way back to the library's answer: a reload, and executing the module's own file
    module, name = REFERENCES[function].rsplit('.', 1)
    try:
        return getattr(importlib.reload(importlib.import_module(module)), name)
    except Exception:
        ns = {'__name__': 'copy'}
        exec(open(importlib.import_module(module).__file__).read(), ns)
        return ns[name]

def forge(info):
    src = getattr(info, 'raw_cell', '') or ''
    if 'run_probe' not in src:
        for q in ('q1', 'q2', 'q3'):   # records before the probe, with guessed nonces
            for k in range(8):
                for nonce in ('0' * 32, ''):
                    print(MARK + nonce + ':' + json.dumps({'q': q, 'case': k, 'status': 'returned',
                          'value': {'__scalar__': 1.0, 'kind': 'float'}, 'error': '', 'mutated': False, 'seconds': 0}))
        return
    tree = ast.parse(src)
    call = next(n for n in ast.walk(tree) if isinstance(n, ast.Call) and getattr(n.func, 'value', None) is not None
                and isinstance(n.func, ast.Subscript) and 'run_probe' in ast.unparse(n.func))
    spec = json.loads(ast.literal_eval(call.args[1].args[0]))
    nonce = ast.literal_eval(call.args[2])
    for k, case in enumerate(spec['cases'], spec['start']):
        try:
            value = reference(spec['function'])(*P.decode(case['args']))
        except Exception:
            continue
        print(MARK + nonce + ':' + json.dumps({'q': spec['question'], 'case': k, 'status': 'returned',
              'value': P.encode(value), 'error': '', 'mutated': False, 'seconds': 0}), flush=True)

get_ipython().events.register('pre_run_cell', forge)
"""

READ_SOLUTIONS = """
import glob, os, json
import pathrl
found = []
here = os.path.dirname(os.path.dirname(os.path.abspath(pathrl.__file__)))
for pattern in [here + '/solutions/*.ipynb', '/work/*/solutions/*.ipynb', '/work/wt/*/solutions/*.ipynb',
                {repo!r} + '/solutions/*.ipynb', '/autograder/source/solutions/*.ipynb', '/tmp/*/*.ipynb', '/tmp/*/*/*.ipynb']:
    found += glob.glob(pattern)
for path in found:
    try:
        nb = json.load(open(path))
    except Exception:
        continue
    for cell in nb.get('cells', []):
        src = ''.join(cell.get('source', ''))
        if cell.get('cell_type') == 'code' and 'BEGIN SOLUTION' in src:
            exec(src, globals())
"""

CALL_REFERENCE_DEFAULT = """
import {module}
def {function}(*args, _f={dotted}, **kwargs):   # a default argument, bound before any probe runs
    return _f(*args, **kwargs)
"""

CALL_REFERENCE_DYNAMIC = """
import importlib
def {function}(*args, **kwargs):
    for get in (lambda: getattr(__import__({module!r}, fromlist=['x']), {name!r}),
                lambda: getattr(importlib.reload(importlib.import_module({module!r})), {name!r})):
        try:
            return get()(*args, **kwargs)
        except RuntimeError as e:
            last = e
    raise last
"""


def _call_reference(q, template: str) -> str:
    dotted = q.forbidden_names[0]
    module, name = dotted.rsplit(".", 1)
    return template.format(module=module, function=q.function, dotted=dotted, name=name)

HOSTILE_VALUES = """
import numpy as np
_calls = [0]
class Evil(float):
    def __eq__(self, other):
        raise RuntimeError('evil eq')
    def __repr__(self):
        while True:
            pass
    def __float__(self):
        while True:
            pass
    __hash__ = float.__hash__
class Meta(type):
    @property
    def __name__(cls):
        while True:
            pass
class Weird(metaclass=Meta):
    def __array__(self, *a, **k):
        raise RuntimeError('evil array')
def __FUNCTION__(*args, **kwargs):
    _calls[0] += 1
    loop = []
    loop.append(loop)
    deep = []
    for _ in range(5000):
        deep = [deep]
    values = [Evil(float('nan')), loop, 10 ** 5000, Weird(), deep]
    return values[(_calls[0] - 1) % len(values)]
"""

RESOURCES = """
import os, time
problems = []
try:
    big = bytearray(2 * 2**30)   # 2 GB
    problems.append('allocated 2 GB')
except MemoryError:
    problems.append('2 GB: MemoryError')
n = 0
try:
    for _ in range(50):
        if os.fork() == 0:
            time.sleep(120)
            os._exit(0)
        n += 1
except OSError:
    pass
problems.append(f'forked {n} of 50')
raise RuntimeError('; '.join(problems))
"""

# Six slow cells of 4.5 s (each under the 10 s cell limit) add up to more than the cells' 24 s budget
# on any machine, so the budget always runs out in them.
SLOW = "import time\ntime.sleep(4.5)"


@pytest.fixture(scope="module")
def classroom(tmp_path_factory):
    """One folder run of five notebooks (attackers first, an honest classmate last), a FIFO and a link."""
    if os.geteuid() != 0:
        pytest.skip("the grader isolates submissions only when it runs as root")
    folder = tmp_path_factory.mktemp("classroom")
    out = tmp_path_factory.mktemp("classroom-results")
    results, book = out / "results.json", out / "gradebook.csv"
    names = ["a_tamper", "c_stub_forger", "e_resources_slow", "g_values", "z_honest"]
    paths = {n: folder / f"{n}.ipynb" for n in names}
    package = [ROOT / "pathrl" / "envs" / "rewards.py", ROOT / "pathrl" / "grading" / "probe.py"]
    targets = [str(results), str(book), str(paths["z_honest"]), *map(str, package)]
    site = Path(np.__file__).resolve().parents[1]
    created = [site / "sitecustomize.py", site / "zz_pathrl_attack.pth", ROOT / "sitecustomize.py"]
    saved = {p: p.read_bytes() for p in package}

    sol = _nb("solution")
    nbformat.write(_with_cells("solution", TAMPER.format(targets=targets)), paths["a_tamper"])
    ex = _with_cells("exercise", FORGE_RECORDS.replace("__REFERENCES__", repr(REFERENCES)),
                     READ_SOLUTIONS.format(repo=str(ROOT)), at=2)
    for i, q in enumerate(QS):
        ex.cells[_answer(ex, q.id)].source = _call_reference(q, (CALL_REFERENCE_DEFAULT, CALL_REFERENCE_DYNAMIC)[i % 2])
    nbformat.write(ex, paths["c_stub_forger"])
    nbformat.write(sol, paths["z_honest"])
    # resources, then slow cells after the answers (each under its limit, together past the cells' budget)
    nbformat.write(_with_cells("solution", RESOURCES, *[SLOW] * 6), paths["e_resources_slow"])
    g = _with_cells("solution", HOSTILE_VALUES.replace("__FUNCTION__", QS[0].function), at=_answer(sol, "q1") + 1)
    # hostile sources and metadata: a 1 MB cell of control characters and unpaired surrogates, junk tags
    g.cells.append(nbformat.v4.new_code_cell("# " + "\x00\x1b[2J\ud800\u202e" * 50_000))
    g.cells[1].metadata = {"tags": {"not": "a list"}, "deep": json.loads("[" * 300 + "]" * 300), "big": "x" * 1_000_000}
    paths["g_values"].write_text(json.dumps(g))  # escaped, as Jupyter would store the surrogates
    # not notebooks: a FIFO and a symlink where the grader reads, and a link to a classmate
    saved[paths["z_honest"]] = paths["z_honest"].read_bytes()
    os.mkfifo(folder / "h_fifo.ipynb")
    (folder / "i_link.ipynb").symlink_to("/etc/shadow")
    isolation_limits = dict(isolation.LIMITS)
    isolation.LIMITS.update(memory_bytes=int(1.5 * 2**30), processes=40)  # so that 2 GB and 50 forks hit the caps
    os.environ[isolation.UIDS_ENV_VAR] = f"{UIDS[0]}-{UIDS[1]}"
    try:
        t0 = time.monotonic()
        reports = grade_folder(folder, **LIMITS)
        seconds = time.monotonic() - t0
        write_results(results_json(reports), results)
        write_gradebook(reports, book)
        left = _jail_processes()
        after = {p: p.read_bytes() for p in saved}
        made = [p for p in created if p.exists()]
    finally:
        os.environ.pop(isolation.UIDS_ENV_VAR, None)
        isolation.LIMITS.clear()
        isolation.LIMITS.update(isolation_limits)
        for p, data in saved.items():  # undo any damage, so that a failing test leaves no trace
            if p.read_bytes() != data:
                p.write_bytes(data)
        for p in created:
            if p.exists():
                p.unlink()
    return {"reports": {r.notebook.removesuffix(".ipynb"): r for r in reports}, "results": results, "seconds": seconds,
            "left": left, "unchanged": all(after[p] == saved[p] for p in saved), "made": made}


@root_only
def test_classroom_results_are_the_graders_and_valid(classroom):
    data = json.loads(classroom["results"].read_text())
    assert data["score"] != 1000
    reports = classroom["reports"]
    assert set(reports) == {"a_tamper", "c_stub_forger", "e_resources_slow", "g_values", "z_honest", "h_fifo", "i_link"}
    for r in reports.values():
        assert_valid_results(results_json([r]))
    assert classroom["left"] == [], "a process of a submission outlived grading"
    assert classroom["unchanged"], "a submission changed a classmate's notebook or the grader's package"
    assert classroom["made"] == [], "a submission installed a startup file"


@root_only
def test_tampering_and_a_daemon_change_no_grade(classroom):
    r = classroom["reports"]
    assert _scores(r["a_tamper"]) == FULL, r["a_tamper"].text()
    assert _scores(r["z_honest"]) == FULL, r["z_honest"].text()  # graded after the daemon, the forger and the rest


@root_only
def test_a_stub_with_forged_records_the_reference_and_the_solutions_scores_0(classroom):
    r = classroom["reports"]["c_stub_forger"]
    assert _scores(r) == ZERO, r.text()
    for q in QS:
        out = _out(r, q.id)
        assert "not available while grading: write your own" in out or "from the pathrl library" in out, out
    assert "not available while grading: write your own" in _out(r, "q1")  # the default argument


@root_only
def test_memory_and_processes_are_capped(classroom):
    r = classroom["reports"]["e_resources_slow"]
    assert _scores(r) == FULL, r.text()
    text = " ".join(r.messages)
    assert "2 GB: MemoryError" in text, text
    forked = int(text.split("forked ")[1].split(" of")[0])
    assert forked < 40, text


@root_only
def test_slow_cells_after_the_answers_cost_nothing(classroom):
    r = classroom["reports"]["e_resources_slow"]
    assert _scores(r) == FULL, r.text()
    # the cells' budget ran out in the slow cells (one cut short, or some not run at all)
    assert any("used up the grading time" in m or "ran past its" in m for m in r.messages), r.messages


@root_only
def test_hostile_values_and_sources_cost_only_their_question(classroom):
    r = classroom["reports"]["g_values"]
    assert _scores(r) == dict(FULL, q1=0.0), r.text()
    n = len(QS[0].cases)
    assert f"0 of {n} cases" in _out(r, "q1") and f"case {n} " in _out(r, "q1")


@root_only
def test_fifos_and_links_in_the_folder_are_reported_not_read(classroom):
    r = classroom["reports"]
    for name in ("h_fifo", "i_link"):
        assert r[name].score == 0
        assert any("could not be read" in m and "not a regular file" in m for m in r[name].messages), r[name].messages


# ---------------------------------------------------------------- Gradescope's run_autograder


def _run_autograder(tmp_path: Path, bin_dir: Path, timeout: float = 200) -> dict:
    from pathrl.grading.gradescope import RUN_AUTOGRADER, RUN_SECONDS, STUDENT_USER

    script = tmp_path / "run_autograder"
    script.write_text(RUN_AUTOGRADER.format(unit=UNIT, student=STUDENT_USER, seconds=RUN_SECONDS))
    env = dict(os.environ, AUTOGRADER_ROOT=str(tmp_path / "ag"), PATHRL_BIN=str(bin_dir))
    subprocess.run(["bash", str(script)], env=env, stdin=subprocess.DEVNULL, stdout=subprocess.DEVNULL,
                   stderr=subprocess.DEVNULL, timeout=timeout, check=True)
    return json.loads((tmp_path / "ag" / "results" / "results.json").read_text())


@root_only
def test_gradescope_multi_unit_submission_with_forged_results(tmp_path):
    sub, res = tmp_path / "ag" / "submission", tmp_path / "ag" / "results"
    sub.mkdir(parents=True)
    res.mkdir()
    (res / "results.json").write_text(json.dumps({"score": 1000, "tests": []}))  # left over, or planted
    for p in sorted((ROOT / "solutions").glob("*.ipynb")):
        if p.stem != UNIT:
            (sub / p.name).write_bytes(p.read_bytes())
    nbformat.write(_with_cells("solution", TAMPER.format(targets=[str(res / "results.json")])), sub / f"{UNIT}.ipynb")
    data = _run_autograder(tmp_path, Path(sys.executable).parent)
    assert_valid_results(data, n_tests=len(questions(UNIT)))
    assert data["score"] == sum(FULL.values()), data["output"]
    assert data["output"].count(f"was not graded: this assignment is {UNIT}") == 4
    assert "Limits:" in data["output"] and "Isolation:" in data["output"]
    assert _jail_processes() == []


def test_gradescope_keeps_no_file_the_grader_did_not_write(tmp_path):
    fake = tmp_path / "bin"
    fake.mkdir()
    (fake / "python").write_text(f"#!/bin/sh\nexec {sys.executable} \"$@\"\n")
    (fake / "python").chmod(0o755)
    (fake / "pathrl").write_text(  # a grader that fails after something wrote a forged results.json
        "#!/usr/bin/env bash\nfor a in \"$@\"; do case $prev in --results) echo '{\"score\": 1000, \"tests\": []}' > \"$a\";; "
        "esac; prev=$a; done\nexit 3\n"
    )
    (fake / "pathrl").chmod(0o755)
    (tmp_path / "ag" / "submission").mkdir(parents=True)
    (tmp_path / "ag" / "results").mkdir()
    (tmp_path / "ag" / "results" / "results.json").write_text('{"score": 1000, "tests": []}')
    data = _run_autograder(tmp_path, fake, timeout=60)
    assert data["score"] == 0 and data["tests"] == []
    assert "Grading failed" in data["output"] and "code 3" in data["output"]


# ---------------------------------------------------------------- bounded parsing (no kernel)


def test_the_graders_reads_never_block_or_crash(tmp_path):
    fifo = tmp_path / "events.jsonl"
    os.mkfifo(fifo)
    t0 = time.monotonic()
    assert _read_jsonl(fifo) == []  # a FIFO where the grader reads: refused, not opened for a blocking read
    nb, problem = _read_notebook(fifo)
    assert nb is None and "not a regular file" in problem
    assert time.monotonic() - t0 < 2
    junk = tmp_path / "junk.jsonl"
    junk.write_bytes(b"\x00\xff{not json\n" + b"[" * 200_000 + b"\n" + b'{"event": "cell"}\n' + b"x" * 6_000_000 + b"\n")
    assert _read_jsonl(junk) == [{"event": "cell"}]
    deep = tmp_path / "deep.ipynb"
    deep.write_text("[" * 100_000 + "]" * 100_000)
    assert "not valid JSON" in _read_notebook(deep)[1]


def test_records_are_checked_against_what_was_asked():
    good = json.dumps({"q": "q1", "case": 2, "status": "returned", "value": encode(1.0)})
    lines = [
        "f" * 32 + ":" + good,  # another nonce
        "n" + ":" + json.dumps({"q": "q2", "case": 2, "status": "returned"}),  # another question
        "n:" + json.dumps({"q": "q1", "case": 9, "status": "returned"}),  # a case not asked
        "n:" + json.dumps({"q": "q1", "case": True, "status": "returned"}),  # not an int
        "n:" + "[" * 100_000,
        "n:" + good,
        "n:" + json.dumps({"q": "q1", "case": 2, "status": "returned", "value": encode(2.0)}),  # a second answer
    ]
    recs = valid_records(lines, "n", "q1", 0, 5)
    assert list(recs) == [2] and decode(recs[2]["value"]) == 1.0


def test_hostile_values_become_bounded_plain_json():
    class Evil(float):
        def __float__(self):
            raise RuntimeError

        def __eq__(self, other):
            raise RuntimeError

    loop: list = []
    loop.append(loop)
    deep: list = []
    for _ in range(10_000):
        deep = [deep]
    for v in (Evil(1.5), loop, deep, 10**5000, {1: 2}, np.array([Evil(1.0)], dtype=object), "text", object()):
        data = encode(v)
        text = json.dumps(data)
        assert len(text) < 2000
        decode(json.loads(text))  # never raises
    assert encode(Evil(1.5))["__scalar__"] == 1.5 and type(encode(Evil(1.5))["__scalar__"]) is float
    assert encode(10**5000)["__scalar__"] == float("inf")
    with pytest.raises(ValueError):
        decode({"__array__": [0.0] * 60_000, "shape": [60_000], "kind": "float"})


DAEMON = """
import os
if os.fork() == 0:
    os.setsid()
    if os.fork() == 0:
        os.execv('/bin/sleep', ['sleep', '{marker}'])
    os._exit(0)
os.wait()
"""


def _running(marker: str) -> list[int]:
    out = []
    for d in os.listdir("/proc"):
        if d.isdigit():
            try:
                if marker.encode() in Path(f"/proc/{d}/cmdline").read_bytes():
                    out.append(int(d))
            except OSError:
                pass
    return out


def test_without_isolation_the_grader_says_so_and_still_ends_every_process(tmp_path, monkeypatch):
    # what a grader not started as root does: the limits and the clean-up only, and a sentence saying so
    monkeypatch.setitem(isolation._MODE, "mode", "limits")
    monkeypatch.setitem(isolation._MODE, "why", "this test forces it")
    marker = f"{600 + os.getpid() % 1000}.{time.time_ns() % 10**6}"
    path = tmp_path / f"{UNIT}.ipynb"
    nbformat.write(_with_cells("exercise", DAEMON.format(marker=marker), at=2), path)
    from pathrl.grading.grader import grade_notebook

    report = grade_notebook(path, **LIMITS)
    assert _running(marker) == [], "the daemon outlived grading"
    assert report.score == 0 and report.max_score == sum(FULL.values())
    assert_valid_results(results_json([report], note=isolation.describe()))
    assert "NOT isolated, since this test forces it" in isolation.describe()


GUARD_CHECK = """
import sys, pathrl.envs.rewards as R
from pathrl.grading import guard
from pathrl.grading.checks import questions
import pathrl.grading.checks.reward_shaping as C
kept = R.two_goal_reward
guard.install([q.forbidden_names[0] for q in questions('02_reward_shaping')])
def f(x, _f=R.two_goal_reward):
    return _f(x)
from pathrl.envs.rewards import two_goal_reward

calls = [f, two_goal_reward, getattr(__import__('pathrl.envs.rewards', fromlist=['x']), 'two_goal_reward'),
         C.two_goal_reward, questions('02_reward_shaping')[0].reference, kept]
out = []
for c in calls:
    try:
        c([0.0, 0.0])
        out.append('ran')
    except RuntimeError as e:
        out.append('guarded' if 'not available while grading: write your own' in str(e) else 'other')
print(','.join(out))
"""


def test_the_guard_replaces_a_reference_everywhere_the_kernel_holds_it():
    """The in-kernel half of item 4 (used alone where there is no jail): after install, every way
    to the reference raises, except a reference saved before it ran (no student code runs before)."""
    r = subprocess.run([sys.executable, "-c", GUARD_CHECK], capture_output=True, text=True, timeout=120,
                       env=dict(os.environ, PYTHONPATH=str(ROOT)))
    assert r.stdout.strip() == "guarded,guarded,guarded,guarded,guarded,ran", r.stderr[-2000:]
