"""pathrl installed from its wheel, run from outside the repository (issue 19): the loaders find
the results the user points them at (``PATHRL_RESULTS``) and say what is missing otherwise,
``pathrl reproduce`` and the loaders agree on the default folder, and ``pathrl autograder
build`` works from the installed package. The wheel carries the LICENSE.

The wheel is installed into a fresh venv (made without pip) whose only other packages are this
interpreter's, through a .pth file, so torch and the rest are reused rather than installed."""

import os
import shutil
import subprocess
import sys
import sysconfig
import zipfile
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[1]


def _run(cmd, cwd, env, timeout=600):  # a guard against a hang: each costs seconds of CPU, but under load waits minutes
    done = subprocess.run(cmd, cwd=cwd, env=env, capture_output=True, text=True, timeout=timeout)
    assert done.returncode == 0, f"{cmd} failed ({done.returncode}):\n{done.stdout}\n{done.stderr}"
    return done


@pytest.fixture(scope="module")
def installed(tmp_path_factory):
    tmp = tmp_path_factory.mktemp("wheel")
    src = tmp / "src"  # build from a copy, so that the checkout gets no build/ or egg-info
    shutil.copytree(REPO / "pathrl", src / "pathrl", ignore=shutil.ignore_patterns("__pycache__"))
    for name in ("pyproject.toml", "README.md", "LICENSE"):
        shutil.copy(REPO / name, src / name)
    env = {k: v for k, v in os.environ.items() if k not in ("PYTHONPATH", "PATHRL_RESULTS", "PATHRL_QUICK")}
    env["PIP_DISABLE_PIP_VERSION_CHECK"] = "1"
    _run([sys.executable, "-m", "pip", "wheel", "--no-deps", "--no-build-isolation", "--quiet",
          "--wheel-dir", str(tmp / "dist"), str(src)], tmp, env)
    (wheel,) = (tmp / "dist").glob("pathrl-*.whl")
    venv = tmp / "venv"
    _run([sys.executable, "-m", "venv", "--without-pip", str(venv)], tmp, env)
    python = venv / "bin" / "python"
    site = Path(_run([str(python), "-c", "import sysconfig; print(sysconfig.get_path('purelib'))"], tmp, env)
                .stdout.strip())
    (site / "_shared_packages.pth").write_text(sysconfig.get_path("purelib") + "\n")
    _run([str(python), "-m", "pip", "install", "--no-deps", "--no-index", "--quiet", str(wheel)], tmp, env)
    outside = tmp / "elsewhere"
    outside.mkdir()
    env["PATH"] = f"{venv / 'bin'}{os.pathsep}{env.get('PATH', '')}"
    return {"wheel": wheel, "python": str(python), "cwd": outside, "env": env, "tmp": tmp}


def _python(inst, code, **env):
    return _run([inst["python"], "-c", code], inst["cwd"], {**inst["env"], **env}).stdout


def test_the_wheel_carries_the_licence(installed):
    names = zipfile.ZipFile(installed["wheel"]).namelist()
    assert any(n.endswith(".dist-info/licenses/LICENSE") for n in names), names
    assert not any(n.startswith(("tests/", "results/", "notebooks/")) for n in names)


def test_loaders_from_the_wheel(installed):
    code = """
import warnings, pathrl, pathrl.resources as r
from pathrl.experiments import saved_runs, pps_trace, exploration_runs
import sys
assert r.checkout() is None and pathrl.__file__.startswith(sys.prefix), pathrl.__file__
with warnings.catch_warnings(record=True) as w:
    warnings.simplefilter('always')
    print('runs', len(saved_runs.find_runs('ppo', 'path', False)), saved_runs.find_classical('path') is None)
    print('trace', pps_trace.load_trace(2) is None)
print('warnings', ' | '.join(str(x.message) for x in w))
comp = exploration_runs.load_comparison()
print('comparison', len(comp.results))
print('status', comp.status())
print('default', r.results_dir('exploration'), r.results_dir('path-following', quick=True))
"""
    out = _python(installed, code)
    assert "runs 0 True" in out and "trace True" in out and "comparison 0" in out
    # one line per thing missing, saying how to get it
    assert "no path-following results in results/path_following: run `pathrl reproduce path-following`" in out
    assert "PATHRL_RESULTS" in out and "clone" in out
    assert "no finished runs in results/exploration" in out
    # where `pathrl reproduce` writes by default, the loaders read: ./results
    assert "default results/exploration results/path_following-quick" in out
    # pointed at the committed results, the same loaders find them
    out = _python(installed, code, PATHRL_RESULTS=str(REPO / "results"))
    runs = int(out.split("runs ")[1].split()[0])
    assert runs > 0 and "trace False" in out and int(out.split("comparison ")[1].split()[0]) > 0
    assert "warnings \n" in out


def test_autograder_build_from_the_wheel(installed):
    done = _run(["pathrl", "autograder", "build", "--unit", "01_bellman", "--out", "ag.zip"], installed["cwd"], installed["env"])
    assert "Traceback" not in done.stderr
    names = zipfile.ZipFile(installed["cwd"] / "ag.zip").namelist()
    assert {"setup.sh", "run_autograder", "pathrl-src/pyproject.toml", "pathrl-src/pathrl/cli.py"} <= set(names)
    pyproject = zipfile.ZipFile(installed["cwd"] / "ag.zip").read("pathrl-src/pyproject.toml").decode()
    assert 'name = "pathrl"' in pyproject and "gymnasium" in pyproject and "[project.scripts]" in pyproject
    version = _run(["pathrl", "--version"], installed["cwd"], installed["env"]).stdout.strip()
    assert version.startswith("pathrl ")
