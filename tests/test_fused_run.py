"""The fused backend inside the reproduction: run_online's record, make_jobs, the CLI and errors."""

import numpy as np
import pytest

pytest.importorskip("pathrl.rl.fused.env")  # JAX set to one thread before it is imported

from pathrl.experiments.exploration import make_jobs, run_online  # noqa: E402
from pathrl.rl import fused  # noqa: E402
from pathrl.rl.backends import FUSED, check_backend  # noqa: E402


@pytest.mark.parametrize("algo", ["ppo", "ddpg", "sac"])
def test_run_online_on_the_fused_backend_records_what_sb3_runs_record(algo):
    kw = dict(timeout_as_terminal=True, obs_clip=5.0 if algo == "ddpg" else None, backend=FUSED)
    r = run_online(algo, False, 3, 1000, **kw)
    assert r["backend"] == "fused" and r["steps"] == 1000 and r["timeout_as_terminal"] is True
    assert r["states"].shape == (1000, 2) and r["states"].dtype == np.float32
    assert len(r["episode_returns"]) == 10 and len(r["evaluations"]) == 10  # quick schedule: after each episode
    assert [e["episode"] for e in r["evaluations"]] == list(range(1, 11))
    assert 0.0 < r["coverage"] <= 100.0 and np.isfinite(r["score"]) and r["compile_seconds"] > 0
    assert ((r["episode_returns"] >= 0) & (r["episode_returns"] <= 200)).all()  # rewards lie in [0, 2]
    again = run_online(algo, False, 3, 1000, **kw)
    np.testing.assert_array_equal(r["states"], again["states"])  # seeded: the same run
    assert r["returns"] == again["returns"]
    other = run_online(algo, False, 4, 1000, **kw)
    assert not np.array_equal(r["states"], other["states"])


def test_fused_runs_the_sb2_preset_only_and_says_what_it_cannot_express():
    with pytest.raises(ValueError, match="preset 'sb2' only"):
        fused.make("sac", preset="sb3")
    with pytest.raises(ValueError, match="obs_clip is SB2's DDPG setting"):
        fused.make("ppo", obs_clip=5.0)
    with pytest.raises(ValueError, match="algo must be one of"):
        fused.make("td3")
    with pytest.raises(ValueError, match=r"init='sb2' on the fused backend is implemented for \['sac', 'ddpg'\] only"):
        run_online("ppo", False, 0, 200, backend=FUSED, init="sb2")  # fused SAC and DDPG take it (test_initialisation)
    with pytest.raises(ValueError, match="backend must be one of"):
        check_backend("fused", "sac")  # make_agent's backends: SB3-API agents only


def test_make_jobs_puts_the_online_runs_on_fused_and_pps_on_the_faster_of_the_others():
    jobs = {j.name: j.kwargs for j in make_jobs([0], 100_000, backend=FUSED)}
    assert {jobs[n]["backend"] for n in jobs if not n.startswith("pps")} == {"fused"}
    assert jobs["pps-s00"].get("backend", "sb3") in ("sb3", "sbx")


def test_the_cli_takes_backend_fused(tmp_path, capsys):
    from pathrl.cli import build_parser

    args = build_parser().parse_args(["reproduce", "exploration", "--backend", "fused", "--out", str(tmp_path)])
    assert args.backend == "fused"


def test_a_reproduction_on_the_fused_backend_writes_its_report(tmp_path):
    from pathrl.experiments.exploration import reproduce

    reproduce(seeds=1, steps=1000, methods=[("ppo", False)], backend=FUSED, out=tmp_path, progress=False)
    readme = (tmp_path / "README.md").read_text()
    assert "fused (jax " in readme and "optax" in readme
    assert (tmp_path / "ppo-s00.npz").exists()


def test_long_online_runs_of_the_sb2_preset_default_to_fused(monkeypatch):
    from pathrl.rl import backends

    assert check_backend(None, "sac", 100_000, allowed=backends.ONLINE_BACKENDS) == "fused"
    assert check_backend(None, "sac", 500, allowed=backends.ONLINE_BACKENDS) == "fused"  # quick mode's too
    assert check_backend(None, "sac", 500) == "sb3"  # an SB3-API agent (make_agent): not fused
    jobs = {j.name: j.kwargs for j in make_jobs([0], 100_000, methods=[("sac", False), ("sac_sb3", False)])}
    assert jobs["sac-s00"]["backend"] == "fused"
    assert jobs["sac_sb3-s00"].get("backend", "sb3") != "fused"  # SB3's preset: the fused loop carries sb2 only
    monkeypatch.setattr(backends, "installed", lambda b: b != "fused")
    assert check_backend(None, "ddpg", 100_000, allowed=backends.ONLINE_BACKENDS) == backends.FASTEST["ddpg"]


def test_an_ablation_variant_runs_on_its_finished_controls_backend(tmp_path):
    from pathrl.experiments.exploration_ablations import ablation_jobs
    from pathrl.experiments.runner import save_result

    (v, job, control), = [t for t in ablation_jobs("timeout_terminal", [0], 100_000) if t[1].kwargs["algo"] == "ddpg"][:1]
    assert control.kwargs["backend"] == job.kwargs["backend"] == "fused"  # nothing finished: the default
    old = {k: val for k, val in control.kwargs.items() if k != "backend"}  # an SB3 control, as committed ones are
    save_result(tmp_path, control.name, {"job": {"name": control.name, "kwargs": old}, "score": 1.0})
    (v2, job2, control2), = [t for t in ablation_jobs("timeout_terminal", [0], 100_000, [tmp_path])
                             if t[1].name == job.name]
    assert "backend" not in control2.kwargs and "backend" not in job2.kwargs  # both on SB3


def test_an_uninstalled_fused_backend_says_which_extra_to_install(monkeypatch):
    from pathrl.rl import backends

    monkeypatch.setattr(backends, "installed", lambda b: b != "fused")
    with pytest.raises(ValueError, match=r"backend 'fused' is not installed: pip install -e '\.\[fused\]'"):
        run_online("sac", False, 0, 200, backend=FUSED)
