"""Questions, their cases, and how a student's answers on them become points and messages.

A :class:`Question` names the function the student writes, the library function it is checked
against (the reference), and a seeded generator of :class:`Case` inputs. A case passes when the
student's return value matches the reference's within a tolerance; the question's points are
shared equally among its cases (partial credit). The messages are written to the student: which
case, on which input, what came back and what was expected.

The same :func:`evaluate` serves the in-notebook feedback (:mod:`pathrl.grading.feedback`) and
the grader (:mod:`pathrl.grading.grader`), so a notebook's ``check("q1")`` and the final grade
agree.
"""

from __future__ import annotations

import copy
from collections.abc import Callable
from dataclasses import dataclass, field
from functools import cached_property

import numpy as np

from pathrl.grading.probe import UnsupportedValue, decode, encode

#: How long one case may run in the in-notebook feedback, in seconds.
FEEDBACK_CASE_SECONDS = 2.0
#: Longest rendering of one value in a message.
MAX_VALUE_CHARS = 120


@dataclass(frozen=True)
class Case:
    """One input to check: ``function(*args, **kwargs)``, with a label saying what it exercises."""

    label: str
    args: tuple
    kwargs: dict = field(default_factory=dict)


@dataclass(frozen=True, eq=False)
class Question:
    """A graded question; see the module docstring.

    ``params`` are the function's parameter names (for messages); ``outputs`` names the parts of a
    tuple result; ``pure`` makes a case fail when the function modifies its inputs; ``forbidden``
    lists library functions (dotted names) an answer may not call, besides the reference.
    """

    id: str
    unit: str
    title: str
    points: float
    function: str
    params: tuple[str, ...]
    reference: Callable
    make_cases: Callable[[np.random.Generator], list[Case]]
    seed: int
    hint: str
    outputs: tuple[str, ...] = ()
    rtol: float = 1e-6
    atol: float = 1e-9
    pure: bool = False
    forbidden: tuple[str, ...] = ()

    @property
    def forbidden_names(self) -> list[str]:
        """The library functions an answer may not call: the reference and ``forbidden``."""
        ref = self.reference
        return [f"{ref.__module__}.{ref.__qualname__}", *self.forbidden]

    @cached_property
    def cases(self) -> list[Case]:
        """The cases, from ``numpy.random.default_rng(seed)``: the same on every call and run.

        Their values went through the JSON encoding once, so the grader's copy, the kernel's copy
        and the feedback's copy are bit-identical.
        """
        made = self.make_cases(np.random.default_rng(self.seed))
        return [Case(c.label, decode(encode(tuple(c.args))), decode(encode(dict(c.kwargs)))) for c in made]

    def expected(self) -> list:
        """The reference's value on every case (computed on copies of the inputs)."""
        return [self.reference(*copy.deepcopy(c.args), **copy.deepcopy(c.kwargs)) for c in self.cases]

    @property
    def name(self) -> str:
        return f"{self.unit} {self.id}: {self.title}"


@dataclass
class CaseOutcome:
    """What a student's function did on one case, wherever it ran.

    ``status`` is ``"returned"``, ``"raised"`` (``error`` holds ``"Type: message"``), ``"timeout"``,
    ``"not_run"`` (``error`` says why) or ``"crashed"`` (the kernel died).
    """

    status: str
    value: object = None
    error: str = ""
    mutated: bool = False
    seconds: float = 0.0


@dataclass
class CaseResult:
    label: str
    passed: bool
    message: str


@dataclass
class QuestionResult:
    question: Question
    score: float
    cases: list[CaseResult]
    output: str

    @property
    def max_score(self) -> float:
        return float(self.question.points)


# ---------------------------------------------------------------- formatting


def fmt(value) -> str:
    """A short, readable rendering of a check input or a returned value."""
    if isinstance(value, np.ndarray):
        s = np.array2string(value, precision=4, threshold=6, edgeitems=2, separator=", ", suppress_small=True)
        s = f"array({s})" if value.ndim else s
    elif isinstance(value, (float, np.floating)):
        s = f"{float(value):.6g}"
    elif isinstance(value, dict):
        s = "{" + ", ".join(f"{k!r}: {fmt(v)}" for k, v in value.items()) + "}"
    elif isinstance(value, tuple):
        s = "(" + ", ".join(fmt(v) for v in value) + ("," if len(value) == 1 else "") + ")"
    elif isinstance(value, list):
        s = "[" + ", ".join(fmt(v) for v in value) + "]"
    elif isinstance(value, UnsupportedValue):
        s = f"a {value.type_name}" + (f" ({value.detail})" if value.detail else "")
    else:
        s = repr(value)
    s = " ".join(s.split())
    return s if len(s) <= MAX_VALUE_CHARS else s[: MAX_VALUE_CHARS - 3] + "..."


def describe_call(q: Question, case: Case) -> str:
    names = list(q.params) + [f"arg{i}" for i in range(len(q.params), len(case.args))]
    parts = [f"{n}={fmt(a)}" for n, a in zip(names, case.args)]
    parts += [f"{k}={fmt(v)}" for k, v in case.kwargs.items()]
    return f"{q.function}({', '.join(parts)})"


def _kind(value) -> str:
    if value is None:
        return "None"
    if isinstance(value, UnsupportedValue):
        return f"a {value.type_name}"
    if isinstance(value, np.ndarray):
        return f"an array of shape {value.shape}" if value.ndim else "a number"
    if isinstance(value, (bool, int, float, np.number)):
        return "a number"
    if isinstance(value, dict):
        return f"a dict with keys {sorted(value)}"
    if isinstance(value, (list, tuple)):
        return f"a {type(value).__name__} of {len(value)} values"
    return f"a {type(value).__name__}"


# ---------------------------------------------------------------- comparison


def compare(got, expected, rtol: float, atol: float, where: str = "") -> str | None:
    """``None`` when ``got`` matches ``expected``, else a sentence saying how it differs."""
    if isinstance(expected, dict):
        if not isinstance(got, dict):
            return f"returned {_kind(got)}{where}; expected a dict with keys {sorted(expected)}"
        if set(got) != set(expected):
            return f"returned a dict with keys {sorted(got)}{where}; expected the keys {sorted(expected)}"
        for k in expected:
            msg = compare(got[k], expected[k], rtol, atol, f"{where}[{k!r}]")
            if msg:
                return msg
        return None
    if isinstance(expected, (tuple, list)):
        if not isinstance(got, (tuple, list)) or len(got) != len(expected):
            return f"returned {_kind(got)}{where}; expected a {type(expected).__name__} of {len(expected)} values"
        for i, (g, e) in enumerate(zip(got, expected)):
            msg = compare(g, e, rtol, atol, f"{where}[{i}]")
            if msg:
                return msg
        return None
    e = np.asarray(expected, dtype=np.float64)
    want = "a single number" if e.ndim == 0 else f"an array of shape {e.shape}"
    if got is None or isinstance(got, (UnsupportedValue, dict, str)):
        return f"returned {_kind(got)}{where}; expected {want}"
    try:
        g = np.asarray(got, dtype=np.float64)
    except (TypeError, ValueError):
        return f"returned {_kind(got)}{where}, which is not numbers; expected {want}"
    if g.shape != e.shape:
        got_kind = "a single number" if g.ndim == 0 else f"an array of shape {g.shape}"
        return f"returned {got_kind}{where}; expected {want}"
    close = np.isclose(g, e, rtol=rtol, atol=atol, equal_nan=True)
    if np.all(close):
        return None
    if e.ndim == 0:
        return f"returned {fmt(float(g))}{where}; expected {fmt(float(e))}"
    bad = np.argwhere(~close)
    err = np.where(close, 0.0, np.abs(np.nan_to_num(g - e, nan=np.inf)))
    worst = tuple(int(i) for i in np.unravel_index(int(np.argmax(err)), e.shape))
    return (
        f"returned wrong values{where} at {len(bad)} of {e.size} entries; at index {worst} you returned "
        f"{fmt(float(g[worst]))}, expected {fmt(float(e[worst]))}"
    )


def _first_line(text: str) -> str:
    return text.strip().splitlines()[0] if text.strip() else text


def judge(q: Question, case: Case, expected, outcome: CaseOutcome) -> CaseResult:
    """One case's verdict and the sentence the student reads."""
    call = describe_call(q, case)
    if outcome.status == "returned":
        if q.pure and outcome.mutated:
            return CaseResult(case.label, False, f"{call} changed its inputs; return new arrays instead")
        msg = compare(outcome.value, expected, q.rtol, q.atol)
        if msg is None:
            return CaseResult(case.label, True, "passed")
        if q.outputs and isinstance(expected, tuple):
            msg += f" (the values are {', '.join(q.outputs)})"
        return CaseResult(case.label, False, f"{call} {msg}")
    if outcome.status == "raised":
        if outcome.error.startswith("NotImplementedError"):
            return CaseResult(case.label, False, f"not answered yet: {q.function} raises NotImplementedError")
        return CaseResult(case.label, False, f"{call} raised {_first_line(outcome.error)}")
    if outcome.status == "timeout":
        return CaseResult(
            case.label,
            False,
            f"{call} did not return within {outcome.seconds:.3g} s (an infinite loop, or a very slow answer?)",
        )
    if outcome.status == "crashed":
        return CaseResult(
            case.label,
            False,
            f"the kernel died while running {call} (does it call os._exit, exit() or crash Python?)",
        )
    return CaseResult(case.label, False, outcome.error or "not run")


def evaluate(q: Question, outcomes: list[CaseOutcome], expected: list | None = None, preface: str = "") -> QuestionResult:
    """Points and the student's message for question ``q`` from one outcome per case."""
    cases = q.cases
    expected = q.expected() if expected is None else expected
    if len(outcomes) != len(cases) or len(expected) != len(cases):
        raise ValueError(f"need one outcome and one expected value per case ({len(cases)})")
    results = [judge(q, c, e, o) for c, e, o in zip(cases, expected, outcomes)]
    n_pass = sum(r.passed for r in results)
    score = float(q.points) * n_pass / len(cases)
    lines = [f"{q.id} ({q.title}): {n_pass} of {len(cases)} cases passed, {score:.3g} of {q.points:g} points."]
    if preface:
        lines.append(preface)
    not_answered = all(r.message.startswith("not answered yet") for r in results)
    if not_answered:
        lines.append(f"Not answered yet: {q.function} still raises NotImplementedError.")
    else:
        for i, r in enumerate(results, 1):
            lines.append(f"  case {i} ({r.label}): {'passed' if r.passed else r.message}")
    if n_pass < len(cases) and not not_answered:
        lines.append(f"Hint: {q.hint}")
    elif n_pass == len(cases):
        lines.append("All cases passed. Well done!")
    return QuestionResult(q, score, results, "\n".join(lines))


def uses_library_message(q: Question, names) -> str:
    return (
        f"{q.function} calls {', '.join(names)} from the pathrl library, which is what the checks compare "
        "against. Write it yourself (with NumPy) to earn the points."
    )


def all_failed(q: Question, reason: str) -> QuestionResult:
    """Zero points for ``q``, with ``reason`` (a sentence to the student) as the message."""
    results = [CaseResult(c.label, False, reason) for c in q.cases]
    header = f"{q.id} ({q.title}): 0 of {len(results)} cases passed, 0 of {q.points:g} points."
    return QuestionResult(q, 0.0, results, f"{header}\n{reason}")
