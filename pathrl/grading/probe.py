"""The code that runs a student's function on the check inputs, and the JSON in between.

The grader pastes this module's source (read when the grader starts, before any submission runs)
into the student's kernel and calls :func:`run_probe` there; the in-notebook feedback calls
:func:`call_case` directly. It imports nothing from pathrl, so a monkeypatched pathrl in the
student's kernel cannot change what the probe does.

Values cross the process boundary as JSON holding only numbers, lists, dicts and a few tags
(:func:`encode`, :func:`decode`); the grader never unpickles anything a submission produced, and
it compares the values against its own references in its own process.
"""

from __future__ import annotations

import contextlib
import json
import math
import signal
import sys
import threading
import time
import traceback
import types

import numpy as np

#: Values larger than this (in array elements) are not sent back; the case then fails.
MAX_ELEMENTS = 50_000
#: Deepest nesting of lists, tuples and dicts that is sent back (and read back).
MAX_DEPTH = 16
#: Integers beyond this are sent as floats (an int of a million digits must not stall anyone).
MAX_INT = 2**53


class UnsupportedValue:
    """What a return value becomes when it is not numbers, arrays, tuples, lists or dicts."""

    def __init__(self, type_name: str, detail: str = ""):
        self.type_name = type_name
        self.detail = detail

    def __repr__(self) -> str:
        return f"<{self.type_name}{': ' + self.detail if self.detail else ''}>"


def type_name(value) -> str:
    """The name of ``value``'s type, read from the C slot (a metaclass cannot fake or stall it)."""
    try:
        return str(type.__dict__["__name__"].__get__(type(value)))[:80]
    except Exception:
        return "object"


def _number(x):
    """A plain bool, int or float from a Python or NumPy scalar, through the base types' own methods
    (so a subclass's ``__float__``, ``__eq__`` or ``__repr__`` is never called)."""
    if isinstance(x, (bool, np.bool_)):
        return bool(int.__index__(int(np.bool_(x)))) if isinstance(x, np.bool_) else bool(int.__index__(x))
    if isinstance(x, np.generic):
        x = x.item()
    if isinstance(x, int):
        n = int.__index__(x)
        if -MAX_INT <= n <= MAX_INT:
            return int(n)
        return float.__float__(int.__float__(n)) if n.bit_length() < 1024 else (math.inf if n > 0 else -math.inf)
    return float.__float__(x)


def encode(value, _budget=None, _depth=0):
    """A JSON-able description of ``value`` (see :func:`decode`); never raises.

    Only plain data comes out: numbers (ints beyond 2**53 as floats), arrays of bool/int/float of at
    most :data:`MAX_ELEMENTS` values in all, and lists, tuples and str-keyed dicts nested at most
    :data:`MAX_DEPTH` deep. Anything else, and anything whose methods raise, becomes an
    ``__unsupported__`` tag naming its type. Subclasses are read through their base type's C
    methods, so a hostile ``__eq__``, ``__repr__``, ``__float__`` or ``__iter__`` is never called.
    """
    budget = [MAX_ELEMENTS] if _budget is None else _budget
    try:
        if _depth > MAX_DEPTH:
            return {"__unsupported__": type_name(value), "detail": f"nested more than {MAX_DEPTH} deep"}
        if value is None:
            return {"__none__": True}
        if isinstance(value, (bool, int, float, np.bool_, np.integer, np.floating)):
            kind = "bool" if isinstance(value, (bool, np.bool_)) else type_name(value)
            return {"__scalar__": _number(value), "kind": kind}
        if isinstance(value, np.ndarray):
            value = value.view(np.ndarray)  # a subclass's methods are not called
            if value.dtype.kind == "c":
                return {"__unsupported__": "ndarray", "detail": "complex numbers"}
            budget[0] -= value.size
            if budget[0] < 0:
                return {"__unsupported__": "ndarray", "detail": f"too large ({value.size} elements)"}
            if value.dtype.kind not in "biuf":
                if value.dtype.kind == "O":
                    items = [encode(v, budget, _depth + 1) for v in value.ravel().tolist()]
                    if all("__scalar__" in i for i in items):
                        flat = [float(i["__scalar__"]) for i in items]
                        return {"__array__": flat, "shape": list(value.shape), "kind": "float"}
                    return {"__unsupported__": "ndarray", "detail": "an object array"}
                try:
                    value = value.astype(np.float64)
                except (TypeError, ValueError):
                    return {"__unsupported__": "ndarray", "detail": f"dtype {value.dtype}"}
            kind = {"b": "bool", "i": "int", "u": "int", "f": "float"}[value.dtype.kind]
            if kind == "int" and value.size and (value.max() > MAX_INT or value.min() < -MAX_INT):
                kind = "float"
            data = value.astype(np.float64).ravel().tolist() if kind == "float" else value.ravel().tolist()
            return {"__array__": data, "shape": list(value.shape), "kind": kind}
        if isinstance(value, dict):
            items = list(dict.items(value))
            budget[0] -= len(items)
            if budget[0] < 0:
                return {"__unsupported__": "dict", "detail": "too long"}
            if not all(type(k) is str for k, _ in items):
                return {"__unsupported__": "dict", "detail": "keys must be strings"}
            return {"__dict__": {str.__str__(k)[:200]: encode(v, budget, _depth + 1) for k, v in items}}
        if isinstance(value, (list, tuple)):
            n = list.__len__(value) if isinstance(value, list) else tuple.__len__(value)
            budget[0] -= n
            if budget[0] < 0:
                return {"__unsupported__": type_name(value), "detail": "too long"}
            items = list.copy(value) if isinstance(value, list) else [tuple.__getitem__(value, i) for i in range(n)]
            kind = "tuple" if isinstance(value, tuple) else "list"
            return {"__seq__": [encode(v, budget, _depth + 1) for v in items], "kind": kind}
        if hasattr(type(value), "__array__") and type_name(value) == "Tensor":  # a torch tensor
            return encode(np.asarray(value.detach().cpu().numpy()), budget, _depth + 1)
        return {"__unsupported__": type_name(value)}
    except RecursionError:
        return {"__unsupported__": type_name(value), "detail": "nested too deep"}
    except Exception as e:  # a hostile object whose methods raise
        return {"__unsupported__": type_name(value), "detail": f"could not be read ({type_name(e)})"}


def decode(data, _depth=0):
    """The value :func:`encode` described: arrays, Python scalars, tuples, lists, dicts, None.

    Raises ValueError on anything else (and on nesting beyond :data:`MAX_DEPTH`, or more than
    :data:`MAX_ELEMENTS` array values), so malformed input never becomes an object.
    """
    if _depth > MAX_DEPTH + 2:
        raise ValueError("nested too deep")
    if not isinstance(data, dict) or len(data) == 0:
        raise ValueError("malformed value")
    if "__none__" in data:
        return None
    if "__scalar__" in data:
        x = data["__scalar__"]
        if isinstance(x, bool):
            return x
        if isinstance(x, int):
            return int(x) if -MAX_INT <= x <= MAX_INT else float(x)
        if isinstance(x, float):
            return float(x)
        raise ValueError("malformed scalar")
    if "__array__" in data:
        kind = data.get("kind")
        dtype = {"bool": np.bool_, "int": np.int64, "float": np.float64}.get(kind)
        if dtype is None:
            raise ValueError("malformed array kind")
        shape = data.get("shape")
        if not isinstance(shape, list) or not all(isinstance(s, int) and s >= 0 for s in shape):
            raise ValueError("malformed array shape")
        flat = data["__array__"]
        if not isinstance(flat, list) or len(flat) > MAX_ELEMENTS or len(shape) > 32:
            raise ValueError("malformed array data")
        if not all(isinstance(x, (int, float)) for x in flat):
            raise ValueError("malformed array data")
        if math.prod(shape) != len(flat):
            raise ValueError("array data does not match its shape")
        return np.array(flat, dtype=dtype).reshape(shape)
    if "__dict__" in data:
        d = data["__dict__"]
        if not isinstance(d, dict):
            raise ValueError("malformed dict")
        return {str(k)[:200]: decode(v, _depth + 1) for k, v in d.items()}
    if "__seq__" in data:
        items = data["__seq__"]
        if not isinstance(items, list):
            raise ValueError("malformed sequence")
        out = [decode(v, _depth + 1) for v in items]
        return tuple(out) if data.get("kind") == "tuple" else out
    if "__unsupported__" in data:
        return UnsupportedValue(str(data["__unsupported__"])[:80], str(data.get("detail", ""))[:200])
    raise ValueError("malformed value")


def dumps(value) -> str:
    return json.dumps(encode(value), allow_nan=True)


def loads(text: str):
    return decode(json.loads(text))


# ---------------------------------------------------------------- calling the student's function


class CaseTimeout(BaseException):
    """Raised inside a student's function when its time is up (a BaseException, so that an
    ``except Exception`` in the student's code does not swallow it)."""


def _same(a, b) -> bool:
    try:
        if isinstance(a, np.ndarray) or isinstance(b, np.ndarray):
            return (
                isinstance(a, np.ndarray)
                and isinstance(b, np.ndarray)
                and a.shape == b.shape
                and bool(np.array_equal(a, b, equal_nan=a.dtype.kind == "f"))
            )
        if isinstance(a, dict):
            return isinstance(b, dict) and set(a) == set(b) and all(_same(a[k], b[k]) for k in a)
        if isinstance(a, (list, tuple)):
            return type(a) is type(b) and len(a) == len(b) and all(_same(x, y) for x, y in zip(a, b))
        return a == b or (a != a and b != b)
    except Exception:
        return False


def _where(exc: BaseException) -> str:
    """`` (line N of your function f)`` for the last frame outside this module, if any."""
    frames = [f for f in traceback.extract_tb(exc.__traceback__) if f.filename != __file__ and "<pathrl" not in f.filename]
    if not frames:
        return ""
    f = frames[-1]
    return f" (in {f.name}, line {f.lineno})"


#: The clock of a case's time limit: the CPU time of the kernel's process (ITIMER_PROF, which
#: raises SIGPROF), not the wall clock, so that a loaded machine never fails a correct answer and
#: the same submission gets the same grade. A case that waits without using the CPU (a sleep, a
#: read that blocks) is stopped by the grading worker's wall-clock backstop instead
#: (:mod:`pathrl.grading.runner`), as is one that ignores SIGPROF.
LIMIT_TIMER, LIMIT_SIGNAL = signal.ITIMER_PROF, signal.SIGPROF


@contextlib.contextmanager
def cpu_time_limit(seconds):
    """Raise :class:`CaseTimeout` in the body once it has used ``seconds`` of CPU time (no limit
    when ``seconds`` is falsy or off the main thread, where signals cannot be received)."""
    if not (seconds and seconds > 0 and threading.current_thread() is threading.main_thread()):
        yield
        return

    def on_limit(signum, frame):
        raise CaseTimeout()

    old_handler = signal.signal(LIMIT_SIGNAL, on_limit)
    try:
        signal.setitimer(LIMIT_TIMER, float(seconds))
        try:
            yield
        finally:
            signal.setitimer(LIMIT_TIMER, 0.0)
    finally:
        signal.signal(LIMIT_SIGNAL, old_handler)


def call_case(fn, args, kwargs, timeout: float):
    """Run ``fn(*args, **kwargs)`` within ``timeout`` seconds of CPU time (:func:`cpu_time_limit`);
    never raises (except KeyboardInterrupt).

    Returns ``(status, value, error, mutated, seconds)`` where ``status`` is ``"returned"``,
    ``"raised"`` or ``"timeout"``; ``mutated`` says whether the call changed its arguments;
    ``seconds`` is wall time.
    """
    before = (decode(encode(tuple(args))), decode(encode(dict(kwargs))))
    t0 = time.perf_counter()
    status, value, error = "returned", None, ""
    try:
        with cpu_time_limit(timeout):
            value = fn(*args, **kwargs)
    except CaseTimeout:
        status = "timeout"
    except KeyboardInterrupt:
        raise
    except BaseException as e:  # SystemExit too: a student's exit() must not end the probe
        try:
            msg = str(e)
        except Exception:
            msg = "(the exception could not be printed)"
        status, error = "raised", f"{type(e).__name__}: {msg[:400]}{_where(e)}"
    seconds = time.perf_counter() - t0
    mutated = not (_same(tuple(args), before[0]) and _same(dict(kwargs), before[1]))
    return status, value, error, mutated, seconds


def _code_names(code, seen=None) -> set:
    seen = set() if seen is None else seen
    if id(code) in seen:
        return set()
    seen.add(id(code))
    names = set(code.co_names)
    for c in code.co_consts:
        if isinstance(c, types.CodeType):
            names |= _code_names(c, seen)
    return names


def library_uses(fn, forbidden) -> list:
    """Which of the dotted names ``forbidden`` (e.g. ``"pathrl.bellman.discounted_return"``)
    ``fn`` is, or reaches through the globals its code names.

    A heuristic against answering an exercise with the very library function it is checked
    against: it sees ``from pathrl.bellman import discounted_return`` and ``B.discounted_return``
    with ``import pathrl.bellman as B``, not every possible indirection.
    """
    forbidden = [str(f) for f in forbidden]

    def qualname(v):  # read through C descriptors only: a hostile class cannot stall or fake them
        if isinstance(v, types.FunctionType):
            m, q = v.__module__, v.__qualname__
        elif isinstance(v, type):
            m, q = type.__dict__["__module__"].__get__(v), type.__dict__["__qualname__"].__get__(v)
        else:
            return ""
        return f"{str.__str__(m)}.{str.__str__(q)}" if type(m) is str and type(q) is str else ""

    try:
        if not isinstance(fn, types.FunctionType):
            return [f for f in forbidden if qualname(fn) == f]
        hits = [f for f in forbidden if qualname(fn) == f]
        code = fn.__code__
        names = _code_names(code)
        g = fn.__globals__
        for n in names:
            v = dict.get(g, n) if isinstance(g, dict) else None
            if v is None:
                continue
            if isinstance(v, types.ModuleType):
                mod = types.ModuleType.__dict__["__dict__"].__get__(v).get("__name__", "")
                hits += [f for f in forbidden if isinstance(mod, str) and f.startswith(mod + ".") and f.rsplit(".", 1)[1] in names]
            else:
                hits += [f for f in forbidden if qualname(v) == f]
        return sorted(set(hits))
    except Exception:
        return []


#: What starts a record line on the probe cell's stdout, before the question's nonce.
RECORD_MARK = "\x1epathrl-record:"


def _safe_str(obj, limit: int = 400) -> str:
    try:
        text = str(obj)
        return text[:limit] if type(text) is str else "(not a string)"
    except BaseException:
        return "(the exception could not be printed)"


def probe_case(fn, args, kwargs, timeout: float, forbidden_code=()) -> dict:
    """One case as the grader's probe runs it: the call, the encoding of what it returned (or of
    its exception) and a watch for calls into the library's reference code, all within the time
    limit. Returns the record the probe sends (plain, bounded JSON)."""
    forbidden = {(str(f), str(q)) for f, q in forbidden_code}
    hits: list = []

    def hook(frame, event, arg):
        if event == "call":
            code = frame.f_code
            if (code.co_filename, code.co_qualname) in forbidden:
                hits.append(f"{code.co_qualname}")

    before = (decode(encode(tuple(args))), decode(encode(dict(kwargs))))
    t0 = time.perf_counter()
    status, value, error, tampered = "timeout", None, "", False
    try:
        with cpu_time_limit(timeout):
            if forbidden:
                sys.setprofile(hook)
                threading.setprofile(hook)
            try:
                got = fn(*args, **kwargs)
                status = "returned"
            except (CaseTimeout, KeyboardInterrupt):
                raise
            except BaseException as e:  # SystemExit too: a student's exit() must not end the probe
                status, got = "raised", None
                error = f"{type_name(e)}: {_safe_str(e)}{_where(e)}"
            finally:
                if forbidden:
                    tampered = sys.getprofile() is not hook
                    sys.setprofile(None)
                    threading.setprofile(None)
            value = encode(got) if status == "returned" else None
    except CaseTimeout:
        status, value = "timeout", None
    seconds = time.perf_counter() - t0
    mutated = not (_same(tuple(args), before[0]) and _same(dict(kwargs), before[1]))
    rec = {"status": status, "value": value, "error": error, "mutated": bool(mutated), "seconds": seconds}
    guarded = status == "raised" and "not available while grading" in error  # that message says it best
    if (hits or tampered) and not guarded:
        rec["uses_library"] = sorted(set(hits))[:5] or ["(the grader's watch on library calls was removed)"]
    return rec


def run_probe(namespace, spec: dict, nonce: str) -> None:
    """In the student's kernel: run one question's cases on ``namespace[function]``.

    Prints one record line per case (``RECORD_MARK``, the nonce the grader sent for this very
    call, then JSON) as soon as the case ends, so cases that ended count even if a later one hangs
    or kills the kernel. The grader's worker reads these lines from this cell's own output only,
    and keeps those that carry its nonce, this question and a case it asked for.
    """
    qid, name, timeout = spec["question"], spec["function"], float(spec["case_timeout"])
    out = sys.stdout

    def emit(record):
        out.write(RECORD_MARK + nonce + ":" + json.dumps(dict(record, q=qid), allow_nan=True) + "\n")
        out.flush()

    fn = namespace.get(name) if isinstance(namespace, dict) else None
    if fn is None:
        emit({"missing": True})
        return
    if not callable(fn):
        emit({"not_callable": type_name(fn)})
        return
    uses = library_uses(fn, spec.get("forbidden", []))
    if uses:
        emit({"uses_library": uses})
        return
    offset = int(spec.get("start", 0))
    for k, case in enumerate(spec["cases"], offset):
        emit({"case": k, "started": True})
        rec = probe_case(fn, decode(case["args"]), decode(case["kwargs"]), timeout, spec.get("forbidden_code", ()))
        emit(dict(rec, case=k))
