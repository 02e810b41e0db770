"""--engine ray across several nodes: a real multi-node Ray cluster on this machine (``ray.cluster_utils.Cluster``:
a head that runs no task and three raylets of one CPU each, every one its own node with its own object store and
worker processes), sharing this machine's disk as nodes share a network filesystem.

A tiny dataset is generated across the nodes and the node rendering scene 0 is removed in the middle of it
(its raylet and workers killed): the scene runs again on another node, and the dataset is complete and the same
bytes as a local run. The simulated estimates, the tracker's output and the evaluation then run across the
nodes that are left, to the local run's bytes."""

from __future__ import annotations

import filecmp
import os
import threading
import time
from pathlib import Path

import pytest

ray = pytest.importorskip("ray", reason="Ray is not installed (pip install 'temporal-pose[ray]'); make install "
                                        "installs it")

from ray.cluster_utils import Cluster  # noqa: E402

from posecore.engine import RayEngine  # noqa: E402
from synth.config import load_config  # noqa: E402
from synth.generate import TMP_PREFIX, generate_dataset  # noqa: E402

pytestmark = pytest.mark.ray

SETS = ["name=Tiny", "scenes=2", "seed=5", "scene.frames=3", "scene.objects.count=[3, 3]",
        "scene.camera.intrinsics={width: 160, height: 120, fx: 153.55, fy: 153.55, cx: 81.44, cy: 59.59}"]
NODE = dict(num_cpus=1, object_store_memory=80 * 1024 ** 2)


def _config():
    return load_config(None, SETS)


@pytest.fixture(scope="module")
def cluster():
    os.environ.setdefault("RAY_USAGE_STATS_ENABLED", "0")
    # a lost node is noticed by the head's health checks: every 0.5 s, dead after 3 misses (Ray's default: 3 s,
    # 5 misses, 15 s of a test waiting for the retry)
    health = {"health_check_initial_delay_ms": 0, "health_check_period_ms": 500, "health_check_timeout_ms": 500,
              "health_check_failure_threshold": 3}
    c = Cluster(initialize_head=True, head_node_args=dict(num_cpus=0, object_store_memory=80 * 1024 ** 2,
                                                          include_dashboard=False, _system_config=health))
    try:
        workers = [c.add_node(**NODE) for _ in range(3)]
        c.wait_for_nodes()
        ray.init(address=c.address, log_to_driver=False)
        yield c, workers
    finally:
        ray.shutdown()
        c.shutdown()


def _same_tree(a: Path, b: Path) -> None:
    files_a = sorted(p.relative_to(a) for p in a.rglob("*") if p.is_file())
    files_b = sorted(p.relative_to(b) for p in b.rglob("*") if p.is_file())
    assert files_a == files_b
    _, mismatch, errors = filecmp.cmpfiles(a, b, [str(f) for f in files_a], shallow=False)
    assert not mismatch and not errors, mismatch


def _ancestors(pid: int) -> list[int]:
    """``pid``'s parent, its parent, ... (from /proc)."""
    out = []
    while pid > 1:
        try:
            stat = Path(f"/proc/{pid}/stat").read_text()
        except OSError:
            break
        pid = int(stat.rsplit(")", 1)[1].split()[1])
        out.append(pid)
    return out


def _node_of(pid: int, nodes) -> object | None:
    """The cluster node whose raylet started worker ``pid``."""
    up = _ancestors(pid)
    for node in nodes:
        raylets = node.all_processes.get("raylet", [])
        if any(info.process.pid in up for info in raylets):
            return node
    return None


def _alive_workers() -> int:
    return sum(1 for n in ray.nodes() if n["Alive"] and n["Resources"].get("CPU", 0) > 0)


def test_a_node_lost_mid_run_leaves_a_complete_dataset_and_the_same_results(cluster, tmp_path):
    c, workers = cluster
    assert _alive_workers() == 3 and ray.cluster_resources()["CPU"] == 3
    local = tmp_path / "local" / "Tiny"
    generate_dataset(_config(), local, workers=1, progress=False)

    out = tmp_path / "ray" / "Tiny"
    removed: list = []
    stop = threading.Event()

    def remove_the_node_rendering_scene_0() -> None:  # its folder is .tmp-000000-PID while it renders
        split = out / "test"
        while not stop.is_set() and not removed:
            for tmp in split.glob(f"{TMP_PREFIX}000000-*") if split.is_dir() else ():
                node = _node_of(int(tmp.name.rsplit("-", 1)[1]), workers)
                if node is not None:
                    c.remove_node(node, allow_graceful=False)
                    removed.append(node)
                    break
            time.sleep(0.005)

    watcher = threading.Thread(target=remove_the_node_rendering_scene_0)
    watcher.start()
    try:
        report = generate_dataset(_config(), out, progress=False, engine=RayEngine(3))
    finally:
        stop.set()
        watcher.join()
    assert removed, "scene 0 was not caught rendering on a worker node"
    deadline = time.monotonic() + 30
    while _alive_workers() != 2 and time.monotonic() < deadline:
        time.sleep(0.2)
    assert _alive_workers() == 2  # the node is gone for good: scene 0 finished elsewhere
    assert report.generated == [0, 1]
    _same_tree(local, out)  # complete, and no temporary folder of the lost node left

    # estimates, tracking and evaluation across the two nodes left, against the same done locally (in this
    # process: --workers 1; the evaluation JSON records --workers, so both runs give the same)
    from synth.cli import main as synth
    from tracker.cli import main as tracker

    for engine, where in (("local", tmp_path / "local"), ("ray", tmp_path / "ray")):
        assert synth(["measure", str(local), "--out", str(where / "m"), "--workers", "1", "--engine", engine,
                      "-q"]) == 0
        csv = where / "m" / "cosypose_Tiny-test.csv"
        assert tracker(["run", str(local), "--detections", str(csv), "--preset", "const-pose-recall",
                        "--out", str(where / "t" / "t.csv"), "--workers", "1", "--engine", engine, "-q"]) == 0
        scored = tmp_path / "local" / "m" / csv.name  # the JSON names the file it scored
        assert tracker(["eval", str(local), str(scored), "--workers", "1", "--out", str(where / "e.json"),
                        "--engine", engine, "-q"]) == 0
    for name in ("m/cosypose_Tiny-test.csv", "m/cosypose_Tiny-test.sidecar.json", "t/t.h5", "e.json"):
        assert (tmp_path / "local" / name).read_bytes() == (tmp_path / "ray" / name).read_bytes(), name
