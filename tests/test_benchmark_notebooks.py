"""benchmarks/notebooks.py's selection, its one line per notebook and its resumable record, with
the notebook runs stubbed (the benchmark itself runs the notebooks in full mode, outside the tests)."""

import importlib.util
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parent.parent


@pytest.fixture()
def bench(monkeypatch):
    spec = importlib.util.spec_from_file_location("bench_notebooks", ROOT / "benchmarks" / "notebooks.py")
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    calls = []

    def fake(path, quick=False, timeout=None, verbose=False):
        calls.append((path.stem, quick))
        return (400.0 if path.stem.startswith("05") else 12.5), "ok"

    monkeypatch.setattr(mod, "time_notebook", fake)
    mod.calls = calls
    return mod


def test_only_selects_by_stem_or_prefix_and_refuses_an_unknown_name(bench, capsys):
    assert [p.stem for p in bench.select(["01", "03_ppo_ddpg", "01_bellman"])] == ["01_bellman", "03_ppo_ddpg"]
    assert len(bench.select([])) == len(list((ROOT / "notebooks").glob("[0-9][0-9]_*.ipynb")))
    with pytest.raises(SystemExit) as err:
        bench.select(["99"])
    assert err.value.code == 2 and "--only: no notebook '99'" in capsys.readouterr().err


def test_one_line_each_with_the_target_and_the_rerun_command_then_resumes(bench, tmp_path, capsys):
    record = tmp_path / "times.json"
    assert bench.main(["--only", "01", "--only", "05", "--record", str(record)]) == 0
    out = capsys.readouterr().out
    line01 = next(ln for ln in out.splitlines() if ln.startswith("01_bellman"))
    assert "12.5 s" in line01 and "0.04" in line01 and "rerun: python benchmarks/notebooks.py --only 01_bellman" in line01
    assert "OVER TARGET" in next(ln for ln in out.splitlines() if ln.startswith("05_"))
    assert bench.calls == [("01_bellman", False), ("05_pps_comparison", False)]
    # a second run skips what is recorded with the same cells; --rerun times it again
    bench.main(["--only", "01", "--record", str(record)])
    assert "recorded" in capsys.readouterr().out and len(bench.calls) == 2
    bench.main(["--only", "01", "--record", str(record), "--rerun"])
    assert len(bench.calls) == 3 and "recorded" not in capsys.readouterr().out
