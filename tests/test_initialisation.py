"""pathrl.rl.initialisation: SB2's ``tf.layers.dense`` initialisation on SB3 models (and where the
fused backend takes it: SAC and DDPG; their layers in tests/test_fused_sac.py and
tests/test_fused_ddpg.py), and the ``sac_init``, ``sac_init_fused``, ``sac_sb2_fused`` and
``ddpg_sb2_nets`` ablations' jobs that use it; ``run_online``'s ``sac_algorithm`` (SB2's SAC v1, the
fused SAC's ``algorithm``; its update in tests/test_fused_sac.py)."""

import json
import math
from pathlib import Path

import numpy as np
import pytest
import torch as th
from torch import nn

from pathrl.envs.double_integrator import DoubleIntegratorEnv
from pathrl.rl.agents import make_agent
from pathrl.rl.initialisation import check_init

ROOT = Path(__file__).resolve().parents[1]


def _linears(module):
    return [m for m in module.modules() if isinstance(m, nn.Linear)]


@pytest.mark.parametrize("algo", ["sac", "ddpg"])
def test_sb2_init_zero_biases_glorot_weights_and_targets_copied(algo):
    torch_init = make_agent(algo, DoubleIntegratorEnv(), seed=0)
    assert any(bool(th.any(m.bias != 0)) for m in _linears(torch_init.policy))  # PyTorch's default: non-zero biases
    m = make_agent(algo, DoubleIntegratorEnv(), seed=0, init="sb2")
    layers = _linears(m.policy)
    assert layers and all(bool(th.all(layer.bias == 0)) for layer in layers)
    for layer in layers:  # Glorot uniform: |w| <= sqrt(6 / (fan_in + fan_out)), and it fills that range
        fan_out, fan_in = layer.weight.shape
        bound = math.sqrt(6.0 / (fan_in + fan_out))
        w = layer.weight.abs().max().item()
        assert w <= bound + 1e-6 and (fan_in * fan_out < 8 or w > 0.5 * bound)
    for online, target in (("critic", "critic_target"), ("actor", "actor_target")):
        if getattr(m.policy, target, None) is not None:
            for a, b in zip(getattr(m.policy, online).parameters(), getattr(m.policy, target).parameters()):
                assert th.equal(a, b), target
    again = make_agent(algo, DoubleIntegratorEnv(), seed=0, init="sb2")
    other = make_agent(algo, DoubleIntegratorEnv(), seed=1, init="sb2")
    obs = np.array([[1.0, 0.5]], dtype=np.float32)
    assert np.array_equal(m.predict(obs, deterministic=True)[0], again.predict(obs, deterministic=True)[0])
    w0, w1 = (_linears(x.policy)[0].weight for x in (m, other))
    assert not th.equal(w0, w1)


def test_bad_init_is_a_clear_error():
    with pytest.raises(ValueError, match=r"init must be one of \[None, 'sb2'\], got 'glorot'"):
        make_agent("sac", DoubleIntegratorEnv(), init="glorot")
    with pytest.raises(ValueError, match=r"needs backend='sb3' \(torch layers\) or 'fused' \(SAC, DDPG\), got 'sbx'"):
        check_init("sb2", "sbx")
    assert check_init(None, "sbx") is None
    assert check_init("sb2", "fused", "sac") == "sb2" and check_init("sb2", "sb3", "ddpg") == "sb2"
    assert check_init("sb2", "fused", "ddpg") == "sb2"
    with pytest.raises(ValueError, match=r"implemented for \['sac', 'ddpg'\] only, got algo='ppo'"):
        check_init("sb2", "fused", "ppo")


def test_sac_init_ablation_jobs_change_only_backend_and_init():
    from pathrl.experiments.exploration_ablations import ablation_jobs

    triples = ablation_jobs("sac_init", [0], 100_000) + ablation_jobs("sac_init_fused", [0], 100_000)
    assert [v.key for v, _, _ in triples] == ["sac_sb3", "sac_sb3_sb2init", "sac_sb2init", "sac_es_sb2init"]
    for v, job, control in triples:
        changed = {k for k in set(job.kwargs) | set(control.kwargs) if job.kwargs.get(k) != control.kwargs.get(k)}
        assert changed <= {"backend", "init"} and job.kwargs["backend"] == ("fused" if v.key.endswith("_sb2init") and "sb3" not in v.key else "sb3")
        assert control.kwargs["algo"] == "sac" and control.kwargs["timeout_as_terminal"] is True
    assert triples[1][1].kwargs["init"] == "sb2" and "init" not in triples[0][1].kwargs


def test_sac_init_fused_variant_is_the_fused_control_with_sb2_init():
    from pathrl.experiments.exploration_ablations import ablation_jobs

    ((v, job, control), es) = ablation_jobs("sac_init_fused", [0], 1000)  # quick mode's budget
    assert es[1].kwargs == {**es[2].kwargs, "backend": "fused", "init": "sb2"} and es[2].kwargs["exploring_starts"]
    assert (v.key, v.label, v.control, job.name) == ("sac_sb2init", "SAC, SB2's init (fused)", ("sac", False),
                                                     "sac_sb2init-s00")
    assert job.kwargs == {**control.kwargs, "backend": "fused", "init": "sb2"} and job.kwargs["steps"] == 1000
    # against the committed fused reproduction: its SAC run is the control, the variant adds init only
    controls = ROOT / "results" / "exploration-fused"
    committed = json.loads((controls / "sac-s00.json").read_text())["job"]["kwargs"]
    assert committed["backend"] == "fused"
    by_key = {v.key: (job, control) for name in ("sac_init", "sac_init_fused")
              for v, job, control in ablation_jobs(name, [0], 100_000, [controls])}
    job, control = by_key["sac_sb2init"]
    assert control.name == "sac-s00" and control.kwargs == committed
    assert job.kwargs == {**committed, "init": "sb2"}
    assert by_key["sac_sb3"][0].kwargs == {**committed, "backend": "sb3"}  # the SB3 variants as they were
    assert by_key["sac_sb3_sb2init"][0].kwargs == {**committed, "backend": "sb3", "init": "sb2"}


def test_run_online_records_the_init():
    from pathrl.experiments.exploration import run_online

    r = run_online("sac", False, 0, 200, backend="sb3", init="sb2")
    assert r["init"] == "sb2" and r["backend"] == "sb3"
    assert "init" not in run_online("sac", False, 0, 200, backend="sb3")


def test_run_online_passes_the_init_to_fused_sac():
    from pathrl.experiments.exploration import run_online

    r = run_online("sac", False, 0, 200, backend="fused", init="sb2")  # fused SAC's net_init
    assert r["init"] == "sb2" and r["backend"] == "fused"


def test_run_online_passes_the_init_to_fused_ddpg():
    from pathrl.experiments.exploration import run_online

    r = run_online("ddpg", True, 0, 200, backend="fused", init="sb2")  # fused DDPG's net_init: SB2's nets
    assert r["init"] == "sb2" and r["backend"] == "fused"
    assert not np.array_equal(r["states"], run_online("ddpg", True, 0, 200, backend="fused")["states"])


def test_ddpg_sb2_nets_variants_are_the_fused_controls_with_sb2_init():
    from pathrl.experiments.exploration_ablations import ABLATIONS, ablation_jobs

    a = ABLATIONS["ddpg_sb2_nets"]
    assert "lines 161-162" in a.changes and "15.5%" in a.tests and "64.8%" in a.tests and "Figure 3" in a.tests
    triples = ablation_jobs("ddpg_sb2_nets", [0], 1000)  # quick mode's budget
    assert [(v.key, v.control, job.name) for v, job, _ in triples] == [
        ("ddpg_sb2nets", ("ddpg", False), "ddpg_sb2nets-s00"), ("ddpg_es_sb2nets", ("ddpg", True), "ddpg_es_sb2nets-s00")]
    for v, job, control in triples:
        assert job.kwargs == {**control.kwargs, "backend": "fused", "init": "sb2"}, v.key
        assert control.kwargs["algo"] == "ddpg" and control.kwargs["exploring_starts"] is v.control[1]
        assert control.kwargs["obs_clip"] == 5.0 and control.kwargs["timeout_as_terminal"] is True  # SB2_JOB_SETTINGS
    # against the committed fused reproduction: its DDPG runs are the controls, the variants add init only
    controls = ROOT / "results" / "exploration-fused"
    for v, job, control in ablation_jobs("ddpg_sb2_nets", [0], 100_000, [controls]):
        committed = json.loads((controls / f"{control.name}.json").read_text())["job"]["kwargs"]
        assert committed["backend"] == "fused" and control.kwargs == committed, v.key
        assert job.kwargs == {**committed, "init": "sb2"}, v.key


def test_run_online_passes_sac_algorithm_to_fused_sac_and_refuses_it_elsewhere():
    from pathrl.experiments.exploration import check_sac_algorithm, run_online

    r = run_online("sac", False, 0, 200, backend="fused", init="sb2", sac_algorithm="sb2")  # SB2's SAC v1
    assert r["sac_algorithm"] == "sb2" and r["init"] == "sb2" and r["backend"] == "fused"
    init_only = run_online("sac", False, 0, 200, backend="fused", init="sb2")
    assert "sac_algorithm" not in init_only
    np.testing.assert_array_equal(r["states"][:100], init_only["states"][:100])  # the same warm-up
    assert not np.array_equal(r["states"], init_only["states"])  # then SB2's update
    with pytest.raises(ValueError, match=r"^sac_algorithm='sb2' \(SB2's SAC v1\) runs on backend='fused' only, "
                                         r"got backend='sb3', whose SAC is SB3's \(v2\)$"):
        run_online("sac", False, 0, 200, backend="sb3", sac_algorithm="sb2")
    with pytest.raises(ValueError, match=r"runs on backend='fused' only, got backend='sbx'"):
        check_sac_algorithm("sb2", "sbx", "sac")
    with pytest.raises(ValueError, match=r"^sac_algorithm='sb2' is SAC's, got algo='ddpg'$"):
        run_online("ddpg", False, 0, 200, backend="fused", sac_algorithm="sb2")
    with pytest.raises(ValueError, match=r"^sac_algorithm must be one of \[None, 'sb2'\], got 'v1'$"):
        run_online("sac", False, 0, 200, backend="fused", sac_algorithm="v1")
    assert check_sac_algorithm(None, "sbx", "ppo") is None


def test_sac_sb2_fused_variants_are_the_fused_controls_with_sb2s_sac_and_init():
    from pathrl.experiments.exploration_ablations import ABLATIONS, ablation_jobs

    a = ABLATIONS["sac_sb2_fused"]
    for text in ("20.4%", "61.0%", "12.0%", "66.5%", "14.5%", "11.1%", "`sac_init_fused`", "claims"):
        assert text in a.tests, text
    for text in ("lines 216-219", "line 236", "lines 213 and 247", "lines 205-209", "lines 14-25", "lines 455-457"):
        assert text in a.changes, text
    change = {"backend": "fused", "init": "sb2", "sac_algorithm": "sb2"}
    triples = ablation_jobs("sac_sb2_fused", [0], 1000)  # quick mode's budget
    assert [(v.key, v.control, job.name) for v, job, _ in triples] == [
        ("sac_sb2", ("sac", False), "sac_sb2-s00"), ("sac_es_sb2", ("sac", True), "sac_es_sb2-s00")]
    for v, job, control in triples:
        assert job.kwargs == {**control.kwargs, **change}, v.key
        assert control.kwargs["algo"] == "sac" and control.kwargs["exploring_starts"] is v.control[1]
        assert control.kwargs["timeout_as_terminal"] is True  # SB2_JOB_SETTINGS: SB2's done at the time limit
    # against the committed fused reproduction: its SAC runs are the controls, the variants add SB2's SAC
    controls = ROOT / "results" / "exploration-fused"
    for v, job, control in ablation_jobs("sac_sb2_fused", [0], 100_000, [controls]):
        committed = json.loads((controls / f"{control.name}.json").read_text())["job"]["kwargs"]
        assert committed["backend"] == "fused" and control.kwargs == committed, v.key
        assert job.kwargs == {**committed, "init": "sb2", "sac_algorithm": "sb2"}, v.key


def test_ddpg_sb2_noise_variants_add_the_stated_noise_to_sb2s_networks():
    """SB2's DDPG networks never leave (0, 0) without noise; ``ddpg_sb2_noise`` gives them Gaussian
    noise of the stated sigma on top of the fused controls, and says that sigma is not the paper's."""
    from pathrl.experiments.exploration_ablations import ABLATIONS, SB2_NETS_NOISE_SIGMA, ablation_jobs

    a = ABLATIONS["ddpg_sb2_noise"]
    assert "not the paper's setting" in a.changes and "15.5%" in a.tests
    triples = ablation_jobs("ddpg_sb2_noise", [0], 1000)
    assert [v.control for v, _, _ in triples] == [("ddpg", False), ("ddpg", True)]
    for _, job, control in triples:
        assert job.kwargs == {**control.kwargs, "backend": "fused", "init": "sb2", "noise_sigma": SB2_NETS_NOISE_SIGMA}
