"""The checks in-process: solutions score full points, wrong answers get partial credit and clear
messages, ``check()`` never raises, and the JSON transport refuses anything but plain data."""

import json
from pathlib import Path

import nbformat
import numpy as np
import pytest

from pathrl.grading import checker, markers
from pathrl.grading.checks import UNITS, question, questions
from pathrl.grading.probe import UnsupportedValue, call_case, decode, encode
from pathrl.grading.questions import compare

pytestmark = pytest.mark.timed  # wall-clock limits: scripts/test runs these alone, after the parallel part

SOLUTIONS = Path(__file__).resolve().parents[1] / "solutions"


def _namespace(unit: str) -> dict:
    """The solution notebook's code cells run here, without the check() cells."""
    nb = nbformat.read(SOLUTIONS / f"{unit}.ipynb", as_version=4)
    ns: dict = {}
    for cell in nb.cells:
        if cell.cell_type == "code" and not markers.is_feedback_cell(cell.source):
            exec(cell.source, ns)
    return ns


@pytest.mark.parametrize("unit", sorted(UNITS))
def test_every_solution_scores_full_points_in_process(unit):
    results = checker(unit).results(namespace=_namespace(unit))
    assert [r.question.id for r in results] == [q.id for q in questions(unit)]
    for r in results:
        assert r.score == r.max_score, r.output
        assert "All cases passed" in r.output


def test_cases_are_seeded_and_identical_across_calls():
    q = question("03_ppo_ddpg", "q1")
    fresh = q.make_cases(np.random.default_rng(q.seed))
    for a, b in zip(q.cases, fresh):
        for x, y in zip(a.args, b.args):
            np.testing.assert_array_equal(x, y)
    assert len({q.seed for u in UNITS for q in questions(u)}) == sum(len(questions(u)) for u in UNITS)


def test_a_partly_right_answer_gets_partial_credit_and_says_where_it_fails():
    def bellman_backup(values, next_state, rewards, gamma):  # discounts twice
        q = rewards + gamma**2 * values[next_state]
        return q, q.max(axis=1)

    (r,) = checker("01_bellman").results("q1", namespace={"bellman_backup": bellman_backup})
    # right only for gamma = 0 (q is the reward table), wrong on the three other cases
    assert r.score == pytest.approx(2 * 1 / 4)
    assert "1 of 4 cases passed" in r.output
    assert "you returned 9.1, expected 10" in r.output  # the worked case: q[0, 1] = 1 + 0.9 * 10
    assert "Hint:" in r.output


def test_in_place_soft_update_fails_with_a_message_about_inputs():
    def soft_update(target, source, tau):
        for k in target:
            target[k] *= 1 - tau
            target[k] += tau * source[k]
        return target

    (r,) = checker("03_ppo_ddpg").results("q3", namespace={"soft_update": soft_update})
    assert r.score < r.max_score
    assert "changed its inputs" in r.output


def test_wrong_shapes_and_tuple_answers_are_explained():
    def bellman_backup(values, next_state, rewards, gamma):
        return rewards + gamma * values[next_state]  # q only, without v

    (r,) = checker("01_bellman").results("q1", namespace={"bellman_backup": bellman_backup})
    assert r.score == 0
    assert "expected a tuple of 2 values" in r.output


def test_answering_with_the_library_function_earns_nothing():
    from pathrl.bellman import bellman_backup

    wrapper: dict = {}
    exec("import pathrl.bellman as B\ndef bellman_backup(v, n, r, g):\n    return B.bellman_backup(v, n, r, g)", wrapper)
    helper: dict = {}
    exec("import numpy as np\ndef bellman_backup(v, n, r, g):\n    q = r + g * g * v[n]\n    return q, q.max(1)", helper)
    for ns in ({"bellman_backup": bellman_backup}, wrapper):
        (r,) = checker("01_bellman").results("q1", namespace=ns)
        assert r.score == 0
        assert "calls pathrl.bellman.bellman_backup from the pathrl library" in r.output
    (r,) = checker("01_bellman").results("q1", namespace=helper)
    assert "from the pathrl library" not in r.output and r.score > 0


def test_check_prints_and_never_raises(capsys):
    check = checker("01_bellman")

    def bellman_backup(values, next_state, rewards, gamma):
        raise ZeroDivisionError("oops")

    check("q1", namespace={"bellman_backup": bellman_backup})
    check("q7")
    check("q2", namespace={})
    check(namespace={"bellman_backup": 3})
    out = capsys.readouterr().out
    assert "raised ZeroDivisionError: oops" in out
    assert "question must be one of ['q1', 'q2', 'q3', 'q4']" in out
    assert "There is no function called value_iteration" in out
    assert "bellman_backup is a int, not a function" in out


def test_check_uses_the_callers_globals(capsys):
    check = checker("01_bellman")
    check("q1")  # this module defines no bellman_backup
    assert "There is no function called bellman_backup" in capsys.readouterr().out


def test_an_infinite_loop_stops_at_the_case_time_limit(capsys):
    def bellman_backup(values, next_state, rewards, gamma):
        while True:
            pass

    check = checker("01_bellman")
    check.case_seconds = 0.2
    check("q1", namespace={"bellman_backup": bellman_backup})
    out = capsys.readouterr().out
    assert "did not return within" in out
    assert "not run: an earlier case timed out" in out


def test_call_case_reports_timeouts_errors_and_mutation():
    status, *_ = call_case(lambda: time_waster(), (), {}, 0.1)
    assert status == "timeout"
    status, _, error, _, _ = call_case(lambda x: 1 / 0, (1,), {}, 1.0)
    assert status == "raised" and error.startswith("ZeroDivisionError")
    a = np.zeros(3)
    status, value, _, mutated, _ = call_case(lambda x: x.__iadd__(1), (a,), {}, 1.0)
    assert status == "returned" and mutated
    status, *_ = call_case(lambda: exit(), (), {}, 1.0)  # SystemExit does not end the caller
    assert status == "raised"


def test_the_case_limit_counts_cpu_time_not_waiting():
    # a loaded machine must not fail a correct answer: a case's limit is CPU time (ITIMER_PROF), so
    # 0.3 s of sleeping passes a 0.1 s limit, while 0.1 s of computing does not (waits are the
    # grading worker's wall-clock backstop's to stop)
    import time

    status, *_, seconds = call_case(lambda: time.sleep(0.3), (), {}, 0.1)
    assert status == "returned" and seconds >= 0.3
    status, *_ = call_case(time_waster, (), {}, 0.1)
    assert status == "timeout"
    import signal

    assert signal.getitimer(signal.ITIMER_PROF) == (0.0, 0.0)  # the timer is off after each case
    assert signal.getsignal(signal.SIGPROF) in (signal.SIG_DFL, None)


def time_waster():
    while True:
        pass


def test_compare_messages():
    assert compare(np.ones(3), np.ones(3), 1e-6, 1e-9) is None
    assert "shape (2,)" in compare(np.ones(2), np.ones(3), 1e-6, 1e-9)
    assert "index (1,)" in compare(np.array([1.0, 5.0, 1.0]), np.ones(3), 1e-6, 1e-9)
    assert "keys" in compare({"a": 1.0}, {"b": 1.0}, 1e-6, 1e-9)
    assert "a single number" in compare(np.ones(1), 1.0, 1e-6, 1e-9)
    assert "returned None" in compare(None, 1.0, 1e-6, 1e-9)
    assert compare([1.0, 2.0], np.array([1.0, 2.0]), 1e-6, 1e-9) is None  # a list is fine for an array


def test_transport_round_trip_and_refusals():
    value = (np.arange(6).reshape(2, 3), {"w": np.ones(2), "n": [1, 2.5, True]}, None, np.float64(np.nan))
    back = decode(json.loads(json.dumps(encode(value))))
    np.testing.assert_array_equal(back[0], value[0])
    assert back[1]["n"] == [1, 2.5, True] and back[2] is None and np.isnan(back[3])
    assert isinstance(decode(encode(object())), UnsupportedValue)
    assert isinstance(decode(encode(np.zeros(3, dtype=complex))), UnsupportedValue)
    for bad in [{}, {"__array__": [1, 2], "shape": [3], "kind": "float"}, {"__array__": ["x"], "shape": [1], "kind": "float"},
                {"__scalar__": "1"}, {"__pickle__": "gASV"}, [1, 2]]:
        with pytest.raises(ValueError):
            decode(bad)
