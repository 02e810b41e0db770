"""--engine ray against the local engine, with real Ray: one local Ray instance of 2 CPUs started by this module
(shared by its tests: Ray takes seconds to start), tiny scenes (160x120, a few frames).

- a dataset, its simulated measurements, the tracker's output and the evaluation JSON are the same bytes (the
  research harness's runs and scores too);
- a worker killed in the middle of a scene: Ray runs the task again and the dataset is still the same bytes;
- a Ray run interrupted (Ctrl-C) is finished by a local run, to the same bytes;
- a bad asset fails the run naming the scene and giving the worker's message;
- workers that do not see the output folder (a per-worker folder stands for a node's own disk) are refused
  before anything is written.
"""

import filecmp
import os
import signal
import subprocess
import sys
import threading
import time
from pathlib import Path

import pytest

ray = pytest.importorskip("ray", reason="Ray is not installed (pip install 'temporal-pose[ray]'); make install "
                                        "installs it")

from posecore.engine import PROBE_PREFIX, RayEngine, TaskFailed  # noqa: E402
from synth.config import load_config  # noqa: E402
from synth.generate import TMP_PREFIX, generate_dataset  # noqa: E402

pytestmark = pytest.mark.ray

ROOT = Path(__file__).resolve().parents[1]
SETS = ["name=Tiny", "scenes=3", "seed=5", "scene.frames=8", "scene.objects.count=[3, 3]",
        "scene.camera.intrinsics={width: 160, height: 120, fx: 153.55, fy: 153.55, cx: 81.44, cy: 59.59}"]


def _config(*extra: str):
    return load_config(None, [*SETS, *extra])


@pytest.fixture(scope="module")
def config_file(tmp_path_factory) -> Path:
    import yaml

    from synth.config import config_to_dict

    path = tmp_path_factory.mktemp("config") / "tiny.yaml"
    path.write_text(yaml.safe_dump(config_to_dict(_config()), sort_keys=False))
    assert load_config(path) == _config()
    return path


@pytest.fixture(scope="module")
def cluster():
    """A local Ray instance of 2 CPUs for the module; yields its address (for drivers in subprocesses)."""
    os.environ.setdefault("RAY_USAGE_STATS_ENABLED", "0")
    ray.init(address="local", num_cpus=2, include_dashboard=False, log_to_driver=False)
    try:
        yield ray.get_runtime_context().gcs_address
    finally:
        ray.shutdown()


@pytest.fixture(scope="module")
def local_dataset(tmp_path_factory):
    out = tmp_path_factory.mktemp("local") / "Tiny"
    generate_dataset(_config(), out, workers=1, progress=False)
    return out


def _same_tree(a: Path, b: Path) -> None:
    files_a = sorted(p.relative_to(a) for p in a.rglob("*") if p.is_file())
    files_b = sorted(p.relative_to(b) for p in b.rglob("*") if p.is_file())
    assert files_a == files_b
    _, mismatch, errors = filecmp.cmpfiles(a, b, [str(f) for f in files_a], shallow=False)
    assert not mismatch and not errors


def _env() -> dict:
    return {**os.environ, "PYTHONPATH": os.pathsep.join([str(ROOT), os.environ.get("PYTHONPATH", "")]),
            "RAY_USAGE_STATS_ENABLED": "0"}


def test_a_dataset_generated_with_ray_is_the_same_bytes(cluster, local_dataset, tmp_path):
    out = tmp_path / "Tiny"
    report = generate_dataset(_config(), out, progress=False, engine=RayEngine(2))
    assert report.generated == [0, 1, 2]
    _same_tree(local_dataset, out)  # every file, scene_extra.h5 and the fingerprint included


def test_a_worker_killed_mid_scene_is_retried_to_the_same_bytes(cluster, local_dataset, tmp_path):
    out = tmp_path / "Tiny"
    killed: list[int] = []
    stop = threading.Event()

    def kill_first_worker() -> None:  # the scene folder being written is .tmp-SCENE-PID: kill that PID
        split = out / "test"
        while not stop.is_set() and not killed:
            for tmp in split.glob(f"{TMP_PREFIX}000000-*") if split.is_dir() else ():
                pid = int(tmp.name.rsplit("-", 1)[1])
                if pid != os.getpid():
                    os.kill(pid, signal.SIGKILL)
                    killed.append(pid)
                    break
            time.sleep(0.002)

    watcher = threading.Thread(target=kill_first_worker)
    watcher.start()
    try:
        report = generate_dataset(_config(), out, progress=False, engine=RayEngine(2))
    finally:
        stop.set()
        watcher.join()
    assert killed, "no worker was caught rendering scene 0"
    assert report.generated == [0, 1, 2]
    _same_tree(local_dataset, out)  # complete, and no temporary folder of the killed worker left


def test_a_ray_run_interrupted_is_finished_locally(cluster, config_file, local_dataset, tmp_path):
    out = tmp_path / "Tiny"
    argv = [sys.executable, "-m", "synth", "generate", str(config_file), "--out", str(out), "--engine", "ray",
            "--address", cluster, "-q"]
    proc = subprocess.Popen(argv, cwd=tmp_path, env=_env(), stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                            text=True)
    def finished_scenes() -> list[str]:  # Ray runs the tasks in no set order: whichever scene is done first
        split = out / "test"
        return sorted(p.name for p in split.iterdir() if not p.name.startswith(".")) if split.is_dir() else []

    deadline = time.monotonic() + 60
    while not finished_scenes() and proc.poll() is None and time.monotonic() < deadline:
        time.sleep(0.01)
    assert proc.poll() is None, "the run ended before a scene was seen finished"
    proc.send_signal(signal.SIGINT)
    _, err = proc.communicate(timeout=60)
    assert proc.returncode == 130, err
    assert "interrupted: finished scenes are kept" in err
    finished = finished_scenes()
    assert 1 <= len(finished) < 3, finished
    report = generate_dataset(_config(), out, workers=1, progress=False)
    assert len(report.skipped) == len(finished)
    _same_tree(local_dataset, out)


def test_a_bad_asset_fails_the_run_with_the_scene_and_the_workers_message(cluster, tmp_path):
    """Flat (zero-volume) meshes pass the driver's checks but MuJoCo refuses them when a worker builds the
    scene: a deterministic error, reported, not retried."""
    import shutil

    import numpy as np
    import trimesh

    from poserender.library import default_models_dir

    models = tmp_path / "models"
    shutil.copytree(default_models_dir(), models)
    for ply in sorted(models.glob("obj_*.ply")):
        mesh = trimesh.load(ply, process=False)
        v = np.array(mesh.vertices)
        v[:, 2] = 0.0
        trimesh.Trimesh(v, mesh.faces, process=False).export(ply)
        ply.with_suffix(".png").unlink(missing_ok=True)
    t0 = time.perf_counter()
    with pytest.raises(TaskFailed, match=r"scene [01] failed on a Ray worker: ValueError: .*mesh volume is too small"):
        generate_dataset(_config(f"models_dir={models}"), tmp_path / "Bad", progress=False, engine=RayEngine(2))
    assert time.perf_counter() - t0 < 60


def test_workers_that_do_not_see_the_output_folder_are_refused(cluster, config_file, tmp_path):
    """A driver whose workers each have a folder of their own (the probe's re-rooting, set for this job's
    workers only) as nodes without a shared filesystem would: exit 2 and one line, nothing written."""
    out = tmp_path / "data" / "Tiny"
    out.parent.mkdir()
    driver = (
        "import sys, ray\n"
        f"ray.init(address={cluster!r}, log_to_driver=False, runtime_env={{'env_vars': "
        f"{{'POSEBOP_ENGINE_PROBE_REROOT': {str(tmp_path / 'node-disks')!r}}}}})\n"
        "from synth.cli import main\n"
        f"sys.exit(main(['generate', {str(config_file)!r}, '--out', {str(out)!r}, '--engine', 'ray']))\n")
    run = subprocess.run([sys.executable, "-c", driver], cwd=tmp_path, env=_env(), capture_output=True, text=True,
                         timeout=90)
    assert run.returncode == 2, run.stderr
    lines = [line for line in run.stderr.splitlines() if line.startswith("synth:")]
    assert len(lines) == 1 and f"workers do not see {out.parent}" in lines[0]
    assert "needs a filesystem that every node mounts" in lines[0]
    assert list(out.parent.iterdir()) == []  # no dataset, no probe file left
    assert any(p.name.startswith(PROBE_PREFIX) for p in (tmp_path / "node-disks").rglob("*"))


def test_the_research_harness_runs_its_variants_as_ray_tasks_to_the_same_bytes(cluster, local_dataset, tmp_path):
    from research.sweep import recall_precision, run_configs
    from synth.measure import load_profile, measure_dataset
    from tracker.config import load_config as tracker_config

    det = measure_dataset(local_dataset, load_profile("cosypose"), tmp_path / "m", progress=False).csv
    jobs = [(name, det, tracker_config(preset=name)) for name in ("const-pose-recall", "const-velocity-recall")]
    h5s = {name: run_configs(local_dataset, jobs, tmp_path / name, [0, 1, 2], workers, log=lambda _: None)
           for name, workers in (("local", 1), ("ray", RayEngine(2)))}
    for tag, _, _ in jobs:
        assert h5s["local"][tag].read_bytes() == h5s["ray"][tag].read_bytes()
    scores = [recall_precision(local_dataset, [det], [0, 1, 2], w) for w in (1, RayEngine(2))]
    assert scores[0] == scores[1]


def test_the_command_lines_take_engine_ray(cluster, local_dataset, tmp_path, capsys):
    """synth measure, tracker run and tracker eval with --engine ray (this process's Ray instance) write what
    they write with the local engine, and print the same summary lines."""
    from synth.cli import main as synth
    from tracker.cli import main as tracker

    printed = {}
    for engine in ("local", "ray"):
        out = tmp_path / engine
        assert synth(["measure", str(local_dataset), "--out", str(out), "--workers", "2", "--engine", engine]) == 0
        csv = next(out.glob("*.csv"))
        assert tracker(["run", str(local_dataset), "--detections", str(csv), "--preset", "const-pose-recall",
                        "--out", str(out / "t" / "t.csv"), "--workers", "2", "--engine", engine]) == 0
        local_csv = tmp_path / "local" / csv.name  # the JSON names the files it scored
        assert tracker(["eval", str(local_dataset), str(local_csv), "--workers", "2", "--out", str(out / "e.json"),
                        "--engine", engine]) == 0
        printed[engine] = [line.replace(str(out), "OUT") for line in capsys.readouterr().out.splitlines()
                           if not line.startswith(("update:", "evaluated in"))]  # timings
    for name in ("cosypose_Tiny-test.csv", "cosypose_Tiny-test.sidecar.json", "t/t.h5", "e.json"):
        assert (tmp_path / "local" / name).read_bytes() == (tmp_path / "ray" / name).read_bytes(), name

    def without_time(csv: Path) -> list[str]:  # `time` is the measured wall time of each update
        return [line.rsplit(",", 1)[0] for line in csv.read_text().splitlines()]

    tracked = [without_time(tmp_path / engine / "t" / "t.csv") for engine in ("local", "ray")]
    assert tracked[0] == tracked[1] and len(tracked[0]) > 1  # a header and estimates
    assert printed["local"] == printed["ray"]


def test_a_ray_tasks_progress_reaches_the_driver(cluster, local_dataset, tmp_path):
    """tracker run on Ray: every frame its tasks tell of reaches the driver's progress, in order."""
    from synth.measure import load_profile, measure_dataset
    from tracker.config import load_config as tracker_config
    from tracker.offline import run_dataset

    det = measure_dataset(local_dataset, load_profile("cosypose"), tmp_path / "m", progress=False).csv
    seen: list[tuple[int, int]] = []
    run_dataset(local_dataset, det, tracker_config(preset="const-pose-recall"), tmp_path / "t.csv",
                progress=lambda k, n: seen.append((k, n)), engine=RayEngine(2))
    done = [k for k, _ in seen]
    assert seen and seen[-1] == (3 * 8, 3 * 8) and done == sorted(set(done))  # 3 scenes of 8 frames
