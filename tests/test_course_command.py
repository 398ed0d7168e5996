"""The README's course command starts a JupyterLab server that answers, with the widget extension."""

import json
import os
import signal
import socket
import subprocess
import time
import urllib.request
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parent.parent


def free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


@pytest.mark.skipif(not (ROOT / ".venv" / "bin" / "jupyter").exists(), reason="needs the set-up .venv")
def test_course_command_starts_jupyterlab_and_stops():
    port, token = free_port(), "pathrl-test"
    cmd = [str(ROOT / "scripts" / "course"), "--no-browser", f"--port={port}", "--ServerApp.ip=127.0.0.1",
           f"--IdentityProvider.token={token}"]
    proc = subprocess.Popen(cmd, cwd=ROOT, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, start_new_session=True)
    try:
        status = None
        deadline = time.time() + 120
        while time.time() < deadline and proc.poll() is None:
            try:
                with urllib.request.urlopen(f"http://127.0.0.1:{port}/api/status?token={token}", timeout=2) as r:
                    status = json.loads(r.read())
                    break
            except OSError:
                time.sleep(0.5)
        assert status is not None, f"JupyterLab did not answer on port {port}"
        with urllib.request.urlopen(f"http://127.0.0.1:{port}/lab?token={token}", timeout=5) as r:
            page = r.read().decode()
        assert r.status == 200 and "JupyterLab" in page
        with urllib.request.urlopen(f"http://127.0.0.1:{port}/api/contents/?token={token}", timeout=5) as r:
            names = {item["name"] for item in json.loads(r.read())["content"]}
        assert "01_bellman.ipynb" in names  # served from notebooks/
        ext = ROOT / ".venv/share/jupyter/labextensions/@jupyter-widgets/jupyterlab-manager/package.json"
        assert ext.exists(), "the ipywidgets JupyterLab extension is not installed: widgets would not be live"
    finally:
        os.killpg(proc.pid, signal.SIGTERM)
        proc.wait(timeout=30)
