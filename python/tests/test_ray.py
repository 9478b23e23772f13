"""`limber eval` on Ray: the serial table, through a killed worker and across two nodes."""

import json
import os
import signal
import subprocess
import sys
import threading
import time
from pathlib import Path

import pytest
from conftest import SMALL, limber

ray = pytest.importorskip("ray")
from ray.cluster_utils import Cluster  # noqa: E402

from limber import ray as limber_ray  # noqa: E402

#: The issue's small table: 2 tasks × 2 methods × 2 seeds (the small config: seconds, not minutes).
TABLE = dict(config=str(SMALL), tasks="ak", methods=["mb", "gbac"], seeds=2)


@pytest.fixture(scope="module")
def serial(tmp_path_factory):
    out = tmp_path_factory.mktemp("serial")
    args = ["eval", "--config", SMALL, "--tasks", "ak", "--methods", "mb,gbac", "--seeds", 2, "--json"]
    return json.loads(limber(*args, "--out", out)), _table(out)


def _table(out):
    """The rows of eval.md's tables (not its wall time)."""
    return [line for line in (Path(out) / "eval.md").read_text().splitlines() if line.startswith("|")]


@pytest.fixture
def local_ray():
    ray.init(num_cpus=2, include_dashboard=False, log_to_driver=False)
    yield
    ray.shutdown()


def test_the_ray_eval_gives_the_serial_table_and_resumes(serial, tmp_path, local_ray):
    rows, nodes = limber_ray.evaluate(tmp_path, progress=lambda m: None, **TABLE)
    assert rows == serial[0]
    assert json.loads((tmp_path / "eval.json").read_text()) == serial[0]
    assert _table(tmp_path) == serial[1]
    assert sum(nodes.values()) == 8
    # Run again: everything is in the folder, nothing runs.
    rows, nodes = limber_ray.evaluate(tmp_path, progress=lambda m: None, **TABLE)
    assert rows == serial[0] and nodes == {}


def test_the_driver_is_the_folders_one_writer(tmp_path):
    from limber import Eval

    ev = Eval(str(tmp_path), **TABLE)
    ev.lock()
    binary = os.environ.get("LIMBER_BIN", str(Path(__file__).resolve().parents[2] / "target/release/limber"))
    p = subprocess.run(
        [binary, "eval", "--config", str(SMALL), "--tasks", "a", "--methods", "mb", "--seeds", "1", "--out", str(tmp_path)],
        capture_output=True,
        text=True,
    )
    assert p.returncode != 0 and f"in use by process {os.getpid()}" in p.stderr, p.stderr
    ev.unlock()


def test_a_killed_driver_resumes_to_the_serial_table(serial, tmp_path):
    """`python -m limber.ray eval` killed (SIGKILL) once its first rollout is stored, then run
    again: the table is the serial one and the stored rollouts are not run again."""
    args = ["--config", str(SMALL), "--tasks", "ak", "--methods", "mb,gbac", "--seeds", "2", "--json"]
    driver = subprocess.Popen(
        [sys.executable, "-m", "limber.ray", "eval", *args, "--out", str(tmp_path)],
        stdout=subprocess.DEVNULL,
        stderr=subprocess.DEVNULL,
    )
    rollouts = tmp_path / "rollouts"
    deadline = time.time() + 300
    while not (rollouts.is_dir() and any(rollouts.glob("*.json"))):
        assert driver.poll() is None and time.time() < deadline, "the driver ended before a rollout was stored"
        time.sleep(0.01)
    driver.kill()
    driver.wait()
    # The killed driver's local Ray goes with it; make sure nothing of it is left.
    subprocess.run([sys.executable, "-m", "ray.scripts.scripts", "stop", "--force"], capture_output=True)
    stored = len(list(rollouts.glob("*.json")))
    assert 0 < stored < 8
    ray.init(num_cpus=2, include_dashboard=False, log_to_driver=False)
    try:
        rows, nodes = limber_ray.evaluate(tmp_path, progress=lambda m: None, **TABLE)
    finally:
        ray.shutdown()
    assert rows == serial[0]
    assert sum(nodes.values()) == 8 - stored


def _workers(name):
    """PIDs of Ray workers that are running task `name` (Ray titles them `ray::name`)."""
    pids = []
    for pid in filter(str.isdigit, os.listdir("/proc")):
        try:
            cmd = Path(f"/proc/{pid}/cmdline").read_bytes().decode(errors="replace")
        except OSError:
            continue
        if cmd.startswith(f"ray::{name}"):
            pids.append(int(pid))
    return pids


def test_a_killed_worker_is_retried_and_the_table_is_the_same(serial, tmp_path, local_ray):
    killed = []

    def killer():
        deadline = time.time() + 120
        while not killed and time.time() < deadline:
            for pid in _workers("_rollout"):
                os.kill(pid, signal.SIGKILL)
                killed.append(pid)
                break
            time.sleep(0.01)

    t = threading.Thread(target=killer)
    t.start()
    rows, _ = limber_ray.evaluate(tmp_path, progress=lambda m: None, **TABLE)
    t.join()
    assert killed, "no rollout worker was seen to kill"
    assert rows == serial[0]


def test_two_nodes_share_the_eval_and_give_the_same_table(serial, tmp_path):
    cluster = Cluster(initialize_head=True, head_node_args={"num_cpus": 1, "include_dashboard": False})
    cluster.add_node(num_cpus=1)
    try:
        ray.init(address=cluster.address, log_to_driver=False)
        cluster.wait_for_nodes()
        assert len([n for n in ray.nodes() if n["Alive"]]) == 2
        rows, nodes = limber_ray.evaluate(tmp_path, progress=lambda m: None, **TABLE)
        assert rows == serial[0]
        assert len(nodes) == 2, f"rollouts ran on {nodes}"
    finally:
        ray.shutdown()
        cluster.shutdown()
