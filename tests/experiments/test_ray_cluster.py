"""A campaign against a Ray cluster, as a user runs one (issue 13): `ray start --head` on
127.0.0.1, then `synsimplex campaign ... --executor ray --address 127.0.0.1:PORT`.

The head is started by this test with ``--block`` in its own session and stopped by signalling
that process (which stops the daemons it started) and then its process group: only what the test
started is stopped, never another Ray on the machine (no ``ray stop``). Every port the head opens
is a free one picked here, its temp dir is private, and every step has a time bound.
"""

from __future__ import annotations

import json
import os
import shutil
import signal
import socket
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[2]
RAY_EXE = Path(sys.executable).with_name("ray")
HEAD_START_S = 90.0  # bound on the head coming up
CAMPAIGN_S = 240.0  # bound on the campaign (workers load or compile the kernels once)
# (a bound on a hang, not a timing: the unreachable-address run fails in a few seconds on a quiet
# machine, and took 60 s — the old bound — under a load of 6 on 2 cores)

pytestmark = pytest.mark.slow


def _free_ports(n: int) -> list[int]:
    socks = [socket.socket() for _ in range(n)]
    try:
        for s in socks:
            s.bind(("127.0.0.1", 0))
        return [s.getsockname()[1] for s in socks]
    finally:
        for s in socks:
            s.close()


def _accepts(port: int) -> bool:
    try:
        with socket.create_connection(("127.0.0.1", port), timeout=1.0):
            return True
    except OSError:
        return False


def _env() -> dict[str, str]:
    env = dict(os.environ, MPLBACKEND="Agg", RAY_USAGE_STATS_ENABLED="0")
    env["PYTHONPATH"] = os.pathsep.join(filter(None, (str(ROOT / "src"), str(ROOT), os.environ.get("PYTHONPATH"))))
    return env


def _stop(head: subprocess.Popen) -> None:
    """Stop the head this test started: SIGTERM to `ray start --block` (it kills the daemons it
    launched), then SIGKILL to whatever is left of its own process group."""
    if head.poll() is None:
        head.send_signal(signal.SIGTERM)
        try:
            head.wait(timeout=30)
        except subprocess.TimeoutExpired:
            pass
    try:
        os.killpg(head.pid, signal.SIGKILL)  # the session started below: pgid == head.pid
    except ProcessLookupError:
        pass
    head.wait(timeout=10)


@pytest.fixture
def ray_head():
    pytest.importorskip("ray", reason="Ray is not installed (pip install 'synergistic-simplex[ray]')")
    if not RAY_EXE.exists():
        pytest.skip(f"Ray is importable but its `ray` executable is not next to the interpreter ({RAY_EXE})")
    port, agent, agent_grpc, runtime_env, metrics = _free_ports(5)
    temp_dir = tempfile.mkdtemp(prefix="rt-", dir="/tmp")  # short: Ray's socket paths must fit 107 chars
    cmd = [str(RAY_EXE), "start", "--head", "--block", "--port", str(port), "--num-cpus", "1",
           "--node-ip-address", "127.0.0.1", "--include-dashboard", "false", "--disable-usage-stats",
           "--dashboard-agent-listen-port", str(agent),
           "--dashboard-agent-grpc-port", str(agent_grpc), "--runtime-env-agent-port", str(runtime_env),
           "--metrics-export-port", str(metrics), "--temp-dir", temp_dir]
    log = open(Path(temp_dir) / "head.log", "w")
    head = subprocess.Popen(cmd, env=_env(), stdout=log, stderr=subprocess.STDOUT, start_new_session=True)
    try:
        deadline = time.monotonic() + HEAD_START_S
        while not _accepts(port):
            if head.poll() is not None or time.monotonic() > deadline:
                log.flush()
                pytest.fail(f"ray head did not come up on port {port}:\n{(Path(temp_dir) / 'head.log').read_text()[-3000:]}")
            time.sleep(0.5)
        yield f"127.0.0.1:{port}"
    finally:
        _stop(head)
        log.close()
        shutil.rmtree(temp_dir, ignore_errors=True)


def test_campaign_on_a_ray_cluster(ray_head, tmp_path):
    out = tmp_path / "camp"
    cmd = [sys.executable, "-m", "synsimplex", "campaign", str(ROOT / "examples" / "campaigns" / "in_envelope_ss.yaml"),
           "--episodes", "3", "--executor", "ray", "--address", ray_head, "--out", str(out)]
    proc = subprocess.run(cmd, env=_env(), capture_output=True, text=True, timeout=CAMPAIGN_S, cwd=tmp_path)
    assert proc.returncode == 0, proc.stdout[-3000:] + proc.stderr[-3000:]
    records = [json.loads(line) for line in (out / "records.jsonl").read_text().splitlines()]
    assert len(records) == 3
    assert sorted(r["seed"] for r in records) == sorted({r["seed"] for r in records})  # three distinct draws
    assert all(r["architecture"] == "ss" and r["collided"] is False for r in records)
    summary = json.loads((out / "summary.json").read_text())
    assert summary["meta"]["executor"] == "ray" and summary["meta"]["episodes"] == 3
    assert "campaign" in proc.stderr or "episodes" in proc.stderr  # progress was reported


def test_unreachable_cluster_is_a_clear_error(tmp_path):
    """The same command without a head: exit 2, the address named, nothing written."""
    pytest.importorskip("ray", reason="Ray is not installed (pip install 'synergistic-simplex[ray]')")
    (port,) = _free_ports(1)
    out = tmp_path / "camp"
    cmd = [sys.executable, "-m", "synsimplex", "campaign", str(ROOT / "examples" / "campaigns" / "in_envelope_ss.yaml"),
           "--episodes", "2", "--executor", "ray", "--address", f"127.0.0.1:{port}", "--out", str(out)]
    proc = subprocess.run(cmd, env=_env(), capture_output=True, text=True, timeout=CAMPAIGN_S, cwd=tmp_path)
    assert proc.returncode == 2
    assert f"cannot connect to Ray at '127.0.0.1:{port}'" in proc.stderr
    assert not (out / "records.jsonl").exists()
