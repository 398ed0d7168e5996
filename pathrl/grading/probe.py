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

import json
import math
import signal
import threading
import time
import traceback
import types

import numpy as np

#: Values larger than this (in array elements) are not sent back; the case then fails.
MAX_ELEMENTS = 50_000


class UnsupportedValue:
    """What a return value becomes when it is not numbers, arrays, tuples, lists or dicts."""

    def __init__(self, type_name: str, detail: str = ""):
        self.type_name = type_name
        self.detail = detail

    def __repr__(self) -> str:
        return f"<{self.type_name}{': ' + self.detail if self.detail else ''}>"


def _number(x):
    if isinstance(x, (bool, np.bool_)):
        return bool(x)
    if isinstance(x, (int, np.integer)):
        return int(x)
    return float(x)


def encode(value, _budget=None):
    """A JSON-able description of ``value`` (see :func:`decode`); never raises."""
    budget = [MAX_ELEMENTS] if _budget is None else _budget
    try:
        if value is None:
            return {"__none__": True}
        if isinstance(value, (bool, int, float, np.bool_, np.integer, np.floating)):
            return {"__scalar__": _number(value), "kind": type(value).__name__}
        if isinstance(value, np.ndarray):
            if value.dtype.kind == "c":
                return {"__unsupported__": "ndarray", "detail": "complex numbers"}
            if value.dtype.kind not in "biuf":
                try:
                    value = value.astype(np.float64)
                except (TypeError, ValueError):
                    return {"__unsupported__": "ndarray", "detail": f"dtype {value.dtype}"}
            budget[0] -= value.size
            if budget[0] < 0:
                return {"__unsupported__": "ndarray", "detail": f"too large ({value.size} elements)"}
            kind = {"b": "bool", "i": "int", "u": "int", "f": "float"}[value.dtype.kind]
            data = value.astype(np.float64).ravel().tolist() if kind == "float" else value.ravel().tolist()
            return {"__array__": data, "shape": list(value.shape), "kind": kind}
        if isinstance(value, dict):
            if not all(isinstance(k, str) for k in value):
                return {"__unsupported__": "dict", "detail": "keys must be strings"}
            return {"__dict__": {k: encode(v, budget) for k, v in value.items()}}
        if isinstance(value, (list, tuple)):
            budget[0] -= len(value)
            if budget[0] < 0:
                return {"__unsupported__": type(value).__name__, "detail": "too long"}
            return {"__seq__": [encode(v, budget) for v in value], "kind": type(value).__name__}
        if hasattr(value, "__array__"):  # e.g. a torch tensor
            return encode(np.asarray(value), budget)
        return {"__unsupported__": type(value).__name__}
    except Exception as e:  # a hostile object whose methods raise
        return {"__unsupported__": type(value).__name__, "detail": f"could not be read ({type(e).__name__})"}


def decode(data):
    """The value :func:`encode` described: arrays, Python scalars, tuples, lists, dicts, None.

    Raises ValueError on anything else, so malformed input never becomes an object.
    """
    if not isinstance(data, dict) or len(data) == 0:
        raise ValueError("malformed value")
    if "__none__" in data:
        return None
    if "__scalar__" in data:
        x = data["__scalar__"]
        if isinstance(x, bool):
            return x
        if isinstance(x, int):
            return int(x)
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
        if not isinstance(flat, list) or not all(isinstance(x, (int, float)) for x in flat):
            raise ValueError("malformed array data")
        if math.prod(shape) != len(flat):
            raise ValueError("array data does not match its shape")
        return np.array(flat, dtype=dtype).reshape(shape)
    if "__dict__" in data:
        d = data["__dict__"]
        if not isinstance(d, dict):
            raise ValueError("malformed dict")
        return {str(k): decode(v) for k, v in d.items()}
    if "__seq__" in data:
        items = data["__seq__"]
        if not isinstance(items, list):
            raise ValueError("malformed sequence")
        out = [decode(v) for v in items]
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


def call_case(fn, args, kwargs, timeout: float):
    """Run ``fn(*args, **kwargs)`` with a time limit; never raises (except KeyboardInterrupt).

    Returns ``(status, value, error, mutated, seconds)`` where ``status`` is ``"returned"``,
    ``"raised"`` or ``"timeout"``; ``mutated`` says whether the call changed its arguments.
    The limit uses SIGALRM, so it only applies on the main thread.
    """
    before = (decode(encode(tuple(args))), decode(encode(dict(kwargs))))
    use_alarm = timeout and timeout > 0 and threading.current_thread() is threading.main_thread()
    old_handler = None

    def on_alarm(signum, frame):
        raise CaseTimeout()

    t0 = time.perf_counter()
    status, value, error = "returned", None, ""
    try:
        if use_alarm:
            old_handler = signal.signal(signal.SIGALRM, on_alarm)
            signal.setitimer(signal.ITIMER_REAL, float(timeout))
        try:
            value = fn(*args, **kwargs)
        finally:
            if use_alarm:
                signal.setitimer(signal.ITIMER_REAL, 0.0)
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
    finally:
        if use_alarm and old_handler is not None:
            signal.signal(signal.SIGALRM, old_handler)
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

    def qualname(v):
        return f"{getattr(v, '__module__', '')}.{getattr(v, '__qualname__', getattr(v, '__name__', ''))}"

    try:
        hits = [f for f in forbidden if qualname(fn) == f]
        code = getattr(fn, "__code__", None)
        if code is None:
            return hits
        names = _code_names(code)
        g = getattr(fn, "__globals__", {})
        for n in names:
            v = g.get(n)
            if v is None:
                continue
            if isinstance(v, types.ModuleType):
                hits += [f for f in forbidden if f.startswith(v.__name__ + ".") and f.rsplit(".", 1)[1] in names]
            else:
                hits += [f for f in forbidden if qualname(v) == f]
        return sorted(set(hits))
    except Exception:
        return []


def run_probe(namespace, spec_path: str, out_path: str) -> None:
    """In the student's kernel: run one question's cases on ``namespace[function]``.

    Appends one JSON line per case to ``out_path`` as soon as the case ends, so cases that ended
    count even if a later one hangs or kills the kernel.
    """
    with open(spec_path) as f:
        spec = json.load(f)
    qid, name, timeout = spec["question"], spec["function"], float(spec["case_timeout"])
    with open(out_path, "a") as out:

        def emit(record):
            out.write(json.dumps(dict(record, q=qid, token=spec["token"]), allow_nan=True) + "\n")
            out.flush()

        fn = namespace.get(name) if isinstance(namespace, dict) else None
        if fn is None:
            emit({"missing": True})
            return
        if not callable(fn):
            emit({"not_callable": type(fn).__name__})
            return
        uses = library_uses(fn, spec.get("forbidden", []))
        if uses:
            emit({"uses_library": uses})
            return
        offset = int(spec.get("start", 0))
        for k, case in enumerate(spec["cases"], offset):
            emit({"case": k, "started": True})
            status, value, error, mutated, seconds = call_case(
                fn, decode(case["args"]), decode(case["kwargs"]), timeout
            )
            emit(
                {
                    "case": k,
                    "status": status,
                    "value": encode(value) if status == "returned" else None,
                    "error": error,
                    "mutated": bool(mutated),
                    "seconds": seconds,
                }
            )
