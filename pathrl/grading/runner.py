"""The grading worker: runs a submission in a fresh kernel, then probes its functions.

``python .../pathrl/grading/runner.py JOB.json`` is started by :mod:`pathrl.grading.grader` as a
separate process, so that nothing the submission does to its kernel (or to the kernel's parent)
can take the grader down. The worker:

1. starts a fresh IPython kernel through the job's kernelspec (the grading jail of
   :mod:`pathrl.grading.sandbox`, always the grader's own Python, whatever the notebook says) and
   runs the guard cell in it before anything else;
2. runs the code cells in order (but not those that only call ``check(...)``, which would
   repeat the probes' work), each with a time limit, all within the cells' budget. A cell that
   raises is recorded and the run goes on. A cell that runs past its limit is interrupted
   (SIGINT); one that ignores it, or kills the kernel, costs a new kernel, in which the cells that
   ran before are replayed (all within the same budget, so the worst case stays bounded);
3. kills what the cells left running (processes of the kernel's uid other than the kernel), then,
   with a budget of their own, runs for each question the probe (:mod:`pathrl.grading.probe`) as
   its own cell, with a nonce fresh for that call; it keeps the record lines of that cell's output
   that carry the nonce, the question and a case it asked for. If a case hangs or kills the
   kernel, it recovers as in 2 and goes on from the next case (after two deaths in a question,
   its other cases are not run);
4. as a child subreaper, kills every descendant left (double-forked daemons included) before it exits.

Outputs are counted and dropped (only error names and messages are kept), so a submission that
prints megabytes costs bandwidth, not memory. The worker writes its events as JSON lines; it never
scores anything: the grader compares the probe's values with its own references.
"""

from __future__ import annotations

import json
import os
import secrets
import sys
import time
import traceback

# Run as a script (see grader._run_worker): its folder must not shadow other modules, and it
# imports nothing from pathrl, so a worker starts in half a second.
if sys.path and os.path.abspath(sys.path[0]) == os.path.dirname(os.path.abspath(__file__)):
    del sys.path[0]
# jsonschema (under nbformat) imports rfc3987_syntax if present, which builds a grammar at import
# and took 3 s per worker here; nbformat never checks the "iri" format it serves.
sys.modules.setdefault("rfc3987_syntax", None)

import nbformat  # noqa: E402
from jupyter_core.utils import run_sync  # noqa: E402
from nbclient import NotebookClient  # noqa: E402
from nbclient.exceptions import CellTimeoutError, DeadKernelError  # noqa: E402

#: Seconds a probe cell may run beyond the question's own time limit before it is killed.
PROBE_SLACK = 2.0
#: What the probe cell's text has in place of its spec file's path (see pathrl.grading.grader).
SPEC_PLACEHOLDER = "__PATHRL_SPEC__"
NONCE_PLACEHOLDER = "__PATHRL_NONCE__"
#: After this many kernel deaths (or restarts) in one question's cases, its other cases are not run
#: (each restart is charged to the probes' budget, and must not eat the other questions'); after this
#: many restarts in all, no question is.
MAX_CRASHES_PER_QUESTION = 1
MAX_RESTARTS = 6
#: Seconds a kernel has to answer again after an interrupt before it is restarted instead.
INTERRUPT_SECONDS = 3.0
#: Characters kept of an error message.
MAX_ERROR_CHARS = 400


#: Longest record line kept from a probe cell (the largest value the probe sends is ~1.5 MB).
MAX_RECORD_CHARS = 4_000_000
#: What starts a record line (pathrl.grading.probe.RECORD_MARK).
RECORD_MARK = "\x1epathrl-record:"


class _Client(NotebookClient):
    """An nbclient client that keeps error outputs only, counts the bytes of the others, and
    collects the probe's record lines from the stdout of the cell being watched."""

    def __init__(self, nb, **kw):
        super().__init__(nb, **kw)
        self.output_bytes = 0
        self.watch: int | None = None  # the index of the probe cell, while it runs
        self.lines: list[str] = []
        self._partial = ""

    def _collect(self, text: str) -> None:
        text = self._partial + text
        *full, self._partial = text.split("\n")
        if len(self._partial) > MAX_RECORD_CHARS:
            self._partial = ""
        for line in full:
            j = line.find(RECORD_MARK)
            if j >= 0 and len(line) - j <= MAX_RECORD_CHARS:
                self.lines.append(line[j + len(RECORD_MARK):])

    def output(self, outs, msg, display_id, cell_index):
        content = msg.get("content", {})
        if cell_index == self.watch and msg.get("msg_type") == "stream" and isinstance(content.get("text"), str):
            self._collect(content["text"])
        if msg.get("msg_type") == "error":
            outs.append(
                nbformat.v4.new_output(
                    "error",
                    ename=str(content.get("ename", ""))[:100],
                    evalue=str(content.get("evalue", ""))[:MAX_ERROR_CHARS],
                    traceback=[],
                )
            )
            return None
        try:
            if "text" in content:
                self.output_bytes += len(content["text"])
            for v in content.get("data", {}).values():
                self.output_bytes += len(v) if isinstance(v, str) else len(json.dumps(v))
        except Exception:
            pass
        return None

    def clear_output(self, outs, msg, cell_index):
        return None


class Session:
    """One kernel at a time, restartable, running cells and probe code with time limits.

    The cells and the probes have separate budgets (``job["budget"]`` from the start,
    ``job["probe_budget"]`` from the first probe), so slow cells cannot use up the probes' time."""

    def __init__(self, job: dict, emit):
        self.job = job
        self.emit = emit
        self.t0 = time.monotonic()
        self.deadline = self.t0 + float(job["budget"])
        self.nb = nbformat.read(job["notebook"], as_version=4)
        self.nb.cells.append(nbformat.v4.new_code_cell(job.get("guard_cell", "")))
        self.guard_index = len(self.nb.cells) - 1
        self.nb.cells.append(nbformat.v4.new_code_cell("pass"))
        self.ping_index = len(self.nb.cells) - 1
        self.client: _Client | None = None
        self.restarts = 0

    def remaining(self) -> float:
        return self.deadline - time.monotonic()

    def start(self) -> bool:
        self.stop()
        t = time.monotonic()
        self.client = _Client(
            self.nb,
            kernel_name=self.job.get("kernel_name", "python3"),
            timeout=1,
            allow_errors=True,
            interrupt_on_timeout=False,
            shutdown_kernel="immediate",
            startup_timeout=int(max(10, min(60, self.remaining()))),
            iopub_timeout=2,
            record_timing=False,
        )
        try:
            self.client.create_kernel_manager()
            self.client.start_new_kernel(cwd=self.job["workdir"], env=self.job["env"])
            self.client.start_new_kernel_client()
        except Exception as e:
            self.emit({"event": "kernel", "status": "failed", "error": f"{type(e).__name__}: {e}"[:MAX_ERROR_CHARS]})
            self.stop()
            return False
        pid = getattr(getattr(self.client.km, "provisioner", None), "pid", None)
        self.emit({"event": "kernel", "status": "started", "pid": pid, "seconds": round(time.monotonic() - t, 3)})
        if self.job.get("guard_cell"):  # the references, out of reach before any student code runs
            rec = self.run(self.guard_index, float(self.job.get("guard_timeout", 60)))
            self.emit({"event": "guard", **rec})
            if rec["status"] != "ok":
                self.stop()
                return False
        return True

    def stop(self) -> None:
        if self.client is None:
            return
        try:
            if self.client.km is not None:
                self.client._cleanup_kernel()
        except Exception:
            pass
        self.client = None

    def run(self, index: int, timeout: float) -> dict:
        """Run code cell ``index`` of the notebook; returns its status record."""
        cell = self.nb.cells[index]
        self.client.timeout = max(1, int(round(timeout)))
        before = self.client.output_bytes
        t = time.monotonic()
        status, ename, evalue = "ok", "", ""
        try:
            self.client.execute_cell(cell, index, store_history=True)
            errors = [o for o in cell.get("outputs", []) if o.get("output_type") == "error"]
            if errors:
                status, ename, evalue = "error", errors[-1].get("ename", ""), errors[-1].get("evalue", "")
        except CellTimeoutError:
            status = "timeout"
        except DeadKernelError:
            status = "dead"
        except Exception as e:  # a broken channel counts as a dead kernel
            status, ename, evalue = "dead", type(e).__name__, str(e)[:MAX_ERROR_CHARS]
        cell.outputs = []
        return {
            "status": status,
            "ename": ename,
            "evalue": evalue,
            "seconds": round(time.monotonic() - t, 3),
            "output_bytes": self.client.output_bytes - before if self.client else 0,
            "limit": self.client.timeout if self.client else timeout,
        }

    interrupted = False  # whether the last recovery was an interrupt (no restart)

    def interrupt(self) -> bool:
        """After a cell ran past its limit: interrupt it (SIGINT, as Jupyter's stop button does) and
        check that the kernel answers again. True when it does: the kernel keeps its state, and no
        cell has to be replayed. False (a cell that ignores SIGINT or spins in C) means restart."""
        if self.client is None or self.client.km is None:
            return False
        try:
            run_sync(self.client.km.interrupt_kernel)()
            self.reconnect()
        except Exception:
            return False
        return self.run(self.ping_index, INTERRUPT_SECONDS)["status"] == "ok"

    def reconnect(self) -> None:
        """New channels to the same kernel, after a cell that timed out.

        nbclient (0.11, with jupyter_client 8.10) leaves the timed-out cell's IOPub reader alive:
        its cancellation is not delivered before the next cell starts, and it goes on taking
        messages off the channel, dropping those of later cells. Each later cell then waits out
        ``iopub_timeout`` and loses its output, a probe its records: a correct answer graded as a
        timeout. Sockets of their own leave that reader nothing to read. Raises (the caller then
        restarts the kernel) when the kernel does not answer within :data:`INTERRUPT_SECONDS`."""
        self.client.kc.stop_channels()
        startup = self.client.startup_timeout
        self.client.startup_timeout = int(INTERRUPT_SECONDS)
        try:
            self.client.start_new_kernel_client()
        finally:
            self.client.startup_timeout = startup

    def recover(self, rec: dict, good: list[int]) -> bool:
        """A kernel that can run cells again after ``rec`` (a timeout or a death); False, without a
        restart, when the phase's budget is spent (the next phase restarts if it needs to)."""
        self.interrupted = False
        if rec["status"] == "timeout":
            kill_strays(self.job.get("kernel_uid"), self)  # a process flood must not block the interrupt
            if self.interrupt():
                self.interrupted = True
                return True
        if self.remaining() <= 1:
            return False
        return self.restart_and_replay(good)

    def restart_and_replay(self, good: list[int]) -> bool:
        """A new kernel, with the cells in ``good`` run again (quietly) to rebuild the state.

        A cell that hangs or kills the kernel on its replay is dropped from ``good``."""
        self.restarts += 1
        if not self.start():
            return False
        for i in list(good):
            if self.remaining() <= 1:
                return False
            rec = self.run(i, min(float(self.job["cell_timeout"]), self.remaining()))
            if rec["status"] in ("timeout", "dead"):
                self.emit({"event": "replay", "index": i, **rec})
                good.remove(i)
                if not self.start():
                    return False
        return True


def _children(pid: int) -> list[int]:
    try:
        with open(f"/proc/{pid}/task/{pid}/children") as f:
            return [int(x) for x in f.read().split()]
    except (OSError, ValueError):
        return []


def kill_strays(uid, session) -> int:
    """SIGKILL every process of the kernel's ``uid`` except the kernel itself (the processes and
    daemons the cells started), so the probes run with the submission's whole process and CPU
    allowance. Returns how many were killed."""
    if uid is None or session.client is None or session.client.km is None:
        return 0
    launcher = getattr(getattr(session.client.km, "provisioner", None), "pid", None)
    if not isinstance(launcher, int):
        return 0
    keep = {launcher, *_children(launcher)}
    killed = 0
    for d in os.listdir("/proc"):
        if not d.isdigit() or int(d) in keep:
            continue
        try:
            with open(f"/proc/{d}/status", "rb") as f:
                line = next(ln for ln in f.read(4096).splitlines() if ln.startswith(b"Uid:"))
            if str(uid).encode() in line.split()[1:3]:
                os.kill(int(d), 9)
                killed += 1
        except (OSError, StopIteration):
            continue
    if killed:
        session.emit({"event": "strays", "killed": killed})
    return killed


def valid_records(lines: list[str], nonce: str, qid: str, start: int, n: int) -> dict[int, dict]:
    """Case index -> the first finished record (else the "started" one) among ``lines``, keeping
    only lines that carry ``nonce`` and are about question ``qid`` and a case in ``[start, n)``;
    a record for the whole question (missing, not callable, uses the library) has key -1."""
    out: dict[int, dict] = {}
    prefix = nonce + ":"
    for line in lines:
        if not line.startswith(prefix):
            continue
        try:
            rec = json.loads(line[len(prefix):])
        except (ValueError, RecursionError):
            continue
        if not isinstance(rec, dict) or rec.get("q") != qid:
            continue
        k = rec.get("case", -1)
        if type(k) is not int or not (k == -1 or start <= k < n):
            continue
        if k == -1:
            if any(key in rec for key in ("missing", "not_callable", "uses_library")) and -1 not in out:
                out[-1] = {key: rec[key] for key in ("missing", "not_callable", "uses_library") if key in rec}
            continue
        if k not in out or ("status" not in out[k] and "status" in rec):
            out[k] = rec
    return out


def run_job(job: dict) -> None:
    events = open(job["events"], "a", encoding="utf-8")

    def emit(rec: dict) -> None:
        events.write(json.dumps(rec) + "\n")
        events.flush()

    session = Session(job, emit)
    emit({"event": "worker", "status": "started"})
    if not session.start():
        emit({"event": "worker", "status": "done"})
        return
    session.deadline = time.monotonic() + float(job["budget"])  # the first start-up is the grader's time
    good: list[int] = []
    alive = True
    feedback = set(job.get("skip", []))  # cells that only call check(): the probes do that work
    for i, cell in enumerate(session.nb.cells[: session.guard_index]):
        if cell.cell_type != "code" or not cell.source.strip() or i in feedback:
            continue
        if not alive or session.remaining() <= 1:
            emit({"event": "cell", "index": i, "status": "skipped"})
            continue
        rec = session.run(i, min(float(job["cell_timeout"]), session.remaining()))
        emit({"event": "cell", "index": i, **rec})
        if rec["status"] in ("timeout", "dead"):
            alive = session.recover(rec, good)
        else:
            good.append(i)

    kill_strays(job.get("kernel_uid"), session)  # what the cells left running cannot slow the probes
    # the probes' own budget starts now, whatever the cells used
    session.deadline = time.monotonic() + float(job.get("probe_budget", job["budget"]))
    if not alive:
        alive = session.restart_and_replay(good)
    probe_cell_index = len(session.nb.cells)
    session.nb.cells.append(nbformat.v4.new_code_cell(""))
    probes = job["probes"]
    for p_index, probe in enumerate(probes):
        qid, n = probe["question"], int(probe["n_cases"])
        q_left = float(job["check_timeout"]) + PROBE_SLACK  # the question's own time, not the restarts'
        start, crashes = 0, 0
        while start < n:
            if crashes >= MAX_CRASHES_PER_QUESTION or session.restarts >= MAX_RESTARTS:
                emit({"event": "probe", "q": qid, "status": "skipped", "why": "crashes", "start": start})
                break
            left = min(q_left, session.remaining())
            if not alive or left <= 0.5:
                why = "question_time" if alive and q_left <= 0.5 else "budget"
                emit({"event": "probe", "q": qid, "status": "skipped", "why": why, "start": start})
                break
            nonce = secrets.token_hex(16)  # fresh for this call: no line printed before it counts
            spec = dict(probe["spec"], start=start, cases=probe["spec"]["cases"][start:])
            session.nb.cells[probe_cell_index].source = (
                job["probe_cell"].replace(SPEC_PLACEHOLDER, repr(json.dumps(spec))).replace(NONCE_PLACEHOLDER, repr(nonce))
            )
            session.client.watch, session.client.lines, session.client._partial = probe_cell_index, [], ""
            rec = session.run(probe_cell_index, left)
            lines = session.client.lines if session.client else []
            if session.client:
                session.client.watch = None
            q_left -= rec["seconds"]
            emit({"event": "probe", "q": qid, "start": start, **rec})
            done = valid_records(lines, nonce, qid, start, n)
            for k in sorted(done):
                emit({"event": "record", "q": qid, "case": k, "record": done[k]})
            if rec["status"] not in ("timeout", "dead") or -1 in done:
                break
            # the case that was running when the kernel hung or died: the first without a result
            k = start
            while k < n and "status" in done.get(k, {}):
                k += 1
            status = "timeout" if rec["status"] == "timeout" else "crashed"
            emit({"event": "case", "q": qid, "case": k, "status": status, "seconds": rec["seconds"]})
            start = k + 1
            if start < n or p_index + 1 < len(probes):
                alive = session.recover(rec, good)
                crashes += not session.interrupted  # a restart (not a mere interrupt) counts
    session.stop()
    emit({"event": "worker", "status": "done", "restarts": session.restarts})
    events.close()


def _become_subreaper() -> None:
    """Orphaned descendants (a double-forked daemon) are re-parented to this worker, not to init,
    so :func:`kill_descendants` finds them even where no uid or namespace isolates the kernel."""
    try:
        import ctypes

        ctypes.CDLL(None).prctl(36, 1, 0, 0, 0)  # PR_SET_CHILD_SUBREAPER
    except Exception:
        pass


def kill_descendants() -> int:
    """SIGKILL every process descended from this one (repeatedly, as killed parents re-parent
    their children here); returns how many were killed."""
    killed = 0
    for _ in range(20):
        todo, found = [os.getpid()], []
        while todo:
            pid = todo.pop()
            try:
                tasks = os.listdir(f"/proc/{pid}/task")
            except OSError:
                continue
            for t in tasks:
                kids = _children_of_task(pid, t)
                found += kids
                todo += kids
        if not found:
            return killed
        for pid in found:
            try:
                os.kill(pid, 9)
                killed += 1
            except OSError:
                pass
        for _ in found:
            try:
                os.waitpid(-1, os.WNOHANG)
            except ChildProcessError:
                break
        time.sleep(0.02)
    return killed


def _children_of_task(pid, task) -> list[int]:
    try:
        with open(f"/proc/{pid}/task/{task}/children") as f:
            return [int(x) for x in f.read().split()]
    except (OSError, ValueError):
        return []


def main(argv=None) -> int:
    argv = sys.argv[1:] if argv is None else argv
    with open(argv[0], encoding="utf-8") as f:
        job = json.load(f)
    _become_subreaper()
    try:
        run_job(job)
    except Exception:
        with open(job["events"], "a", encoding="utf-8") as f:
            f.write(json.dumps({"event": "worker", "status": "crashed", "error": traceback.format_exc()[-2000:]}) + "\n")
        return 1
    finally:
        kill_descendants()
    return 0


if __name__ == "__main__":
    sys.exit(main())
