"""Executors: serial, the local pool and a real local Ray instance give the same bytes; a worker
killed with SIGKILL costs only its own episode; SIGTERM and kill -9 of the main process leave
no worker behind and lose no finished episode."""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pandas as pd
import pytest

from ua_sumo.experiment import main

ROOT = Path(__file__).resolve().parent.parent
# The runner's mechanics, without the embedded default's UA and detector (short episodes).
SUMO_SMALL = ["--episodes", "2", "--duration", "2", "--no-progress", "--record",
              "--set", "traffic.density_veh_per_km_lane=4", "--set", "faults.kind=none",
              "--set", "detector.kinds=[]"]  # fmt: skip


def _traces(out: Path) -> dict[str, bytes]:
    return {p.name: p.read_bytes() for p in sorted((out / "episodes").glob("*.parquet"))}


@pytest.mark.sumo
def test_serial_pool_and_ray_give_byte_identical_traces(tmp_path):
    pytest.importorskip("ray", reason="Ray is an extra; `make test` installs it")
    outs = {}
    for name, args in (
        ("serial", ["--executor", "serial"]),
        ("pool", ["--executor", "pool", "--workers", "2"]),
        ("ray", ["--ray", "local", "--workers", "2"]),
    ):
        outs[name] = tmp_path / name
        assert main([*SUMO_SMALL, *args, "--out", str(outs[name])]) == 0
        run = pd.read_json(outs[name] / "run.json", typ="series")
        assert run["executor"] == name
    serial = _traces(outs["serial"])
    assert len(serial) == 2
    assert _traces(outs["pool"]) == serial
    assert _traces(outs["ray"]) == serial


def test_pool_start_methods(monkeypatch):
    from ua_sumo.experiment import executors
    from ua_sumo.experiment.executors import PoolExecutor, fork_is_safe

    with pytest.raises(ValueError, match="start_method"):
        PoolExecutor(1, start_method="forkserver")
    with pytest.raises(ValueError, match="max_episodes"):
        PoolExecutor(1, max_episodes=0)
    assert fork_is_safe()  # Linux, no simulation open in the test process
    assert PoolExecutor(1)._method() == "fork"
    # An open SUMO simulation would come along into a forked worker: spawn instead, and a
    # pool that insists on fork says why.
    import ua_sumo.sim.sumo_world as sumo_world

    monkeypatch.setattr(sumo_world, "_active_world", object())
    assert not executors.fork_is_safe()
    assert PoolExecutor(1)._method() == "spawn"
    with pytest.raises(RuntimeError, match="SUMO simulation is open"):
        PoolExecutor(1, start_method="fork")._method()


def test_prepare_loads_the_configured_detectors(monkeypatch):
    """Forked workers inherit what ``prepare`` loaded: with a detector on, its modules."""
    import sys

    from ua_sumo.experiment import resolve_config
    from ua_sumo.experiment.executors import prepare

    monkeypatch.delitem(sys.modules, "ua_sumo.detect.model_based", raising=False)
    prepare(resolve_config(None, ["detector.kinds=[]"]))
    assert "ua_sumo.detect.model_based" not in sys.modules
    prepare(resolve_config(None, ['detector.kinds=["model_based"]']))
    assert "ua_sumo.detect.model_based" in sys.modules


def test_prepare_settles_every_egos_start(monkeypatch):
    """After ``prepare`` each ego of each road starts steady without the pedal search (libsumo
    imported too), so a worker's first episode costs what its later ones do."""
    import sys

    from ua_sumo.experiment import resolve_config
    from ua_sumo.experiment.executors import prepare
    from ua_sumo.road import load_road
    from ua_sumo.vehicle import plant
    from ua_sumo.vehicle.plant import Vehicle

    monkeypatch.setattr(plant, "_SETTLED", {})
    roads = ("oval_climb", "flat_hill")
    config = resolve_config(
        None, ['experiment.roads=["oval_climb", "flat_hill"]', "episode.egos=2",
               "episode.ego_start_s_m=400.0", "detector.kinds=[]"],
    )  # fmt: skip
    prepare(config)
    assert "libsumo" in sys.modules
    steps = []
    step = Vehicle.step
    monkeypatch.setattr(Vehicle, "step", lambda self, *a: steps.append(1) or step(self, *a))
    grades = set()
    for name in roads:
        for j in range(2):
            grade = load_road(name).at(400.0 + j * config.episode.ego_spacing_m).grade
            grades.add(grade)
            Vehicle().reset(config.episode.ego_start_speed_mps, grade)
    assert steps == [] and len(grades) >= 2 and len(plant._SETTLED) == len(grades)
    Vehicle().reset(config.episode.ego_start_speed_mps + 1.0, 0.0)  # not an ego's start
    assert len(steps) > 1000


@pytest.mark.sumo
def test_forked_and_spawned_workers_give_the_serial_bytes(tmp_path):
    """Forked workers run on the main process's loaded kernels and car model; spawned ones
    load their own: the episodes are the same bytes."""
    from ua_sumo.experiment import resolve_config
    from ua_sumo.experiment.executors import PoolExecutor, SerialExecutor, prepare

    config = resolve_config(
        None,
        ["experiment.episodes=3", "episode.duration_s=1.0", "experiment.record=[]",
         "traffic.density_veh_per_km_lane=4", "faults.kind=none", "detector.kinds=[]"],
    )  # fmt: skip
    prepare(config)

    def files(executor) -> dict[int, dict[str, bytes]]:
        out = {r.index: r.files for r in executor.run(config, range(3))}
        executor.close()
        return out

    serial = files(SerialExecutor())
    forked = PoolExecutor(2, max_episodes=1, start_method="fork")  # recycled after each one
    assert files(forked) == serial
    assert forked.started == 3
    assert files(PoolExecutor(1, start_method="spawn")) == serial


# ---------------------------------------------------------------------- real processes


def _start(out: Path, *extra: str, points: int = 30) -> subprocess.Popen:
    cmd = [
        sys.executable, "-m", "ua_sumo.experiment",
        str(ROOT / "experiments" / "car_following_independent.toml"),
        "--out", str(out), "--no-progress", "--workers", "2",
        "--set", f"car_following.points={points}", *extra,
    ]  # fmt: skip
    return subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)


def _children(pid: int) -> list[int]:
    """The pool's worker processes under ``pid`` (forked or spawned; not multiprocessing's
    resource tracker)."""
    out = []
    for entry in Path("/proc").iterdir():
        if not entry.name.isdigit():
            continue
        try:
            stat = (entry / "stat").read_text()
            cmdline = (entry / "cmdline").read_bytes().replace(b"\0", b" ").decode()
        except OSError:
            continue
        ppid = int(stat.rsplit(")", 1)[1].split()[1])
        if ppid == pid and "resource_tracker" not in cmdline:
            out.append(int(entry.name))
    return out


def _wait_for(predicate, timeout_s: float, what: str):
    end = time.monotonic() + timeout_s
    while time.monotonic() < end:
        value = predicate()
        if value:
            return value
        time.sleep(0.1)
    raise AssertionError(f"timed out waiting for {what}")


def _alive(pid: int) -> bool:
    try:
        stat = Path(f"/proc/{pid}/stat").read_text()
    except OSError:
        return False
    return stat.rsplit(")", 1)[1].split()[0] != "Z"


def _done(out: Path) -> list[Path]:
    return sorted((out / "episodes").glob("ep*.done.json"))


def test_a_worker_killed_with_sigkill_costs_only_its_episode(tmp_path):
    out = tmp_path / "k"
    # 120-s cars (about 6 s each here): the kill 2 s after the workers appear lands inside a
    # first episode, however fast the loop gets (30-s cars were all done by then).
    proc = _start(out, "--episodes", "4", points=120)
    workers = _wait_for(lambda: len(_children(proc.pid)) == 2 and _children(proc.pid), 120,
                        "two workers")  # fmt: skip
    time.sleep(2.0)  # they are inside their first episodes
    os.kill(workers[0], signal.SIGKILL)
    text, _ = proc.communicate(timeout=300)
    assert proc.returncode == 1, text
    summary = pd.read_csv(out / "summary.csv")
    assert list(summary["episode"]) == [0, 1, 2, 3]
    failed = summary[summary["status"] == "failed"]
    assert len(failed) == 1 and failed["cause"].iloc[0] == "worker process was killed by SIGKILL"
    assert (summary["status"] == "ok").sum() == 3
    # Run again: only the lost episode runs.
    proc = _start(out, "--episodes", "4", points=120)
    text, _ = proc.communicate(timeout=300)
    assert proc.returncode == 0, text
    statuses = pd.read_csv(out / "summary.csv")["status"].tolist()
    assert statuses.count("ok (kept)") == 3 and statuses.count("ok") == 1


def test_sigterm_stops_cleanly_and_the_run_resumes(tmp_path):
    out = tmp_path / "t"
    proc = _start(out, "--episodes", "6")
    _wait_for(lambda: _done(out), 180, "a finished episode")
    workers = _children(proc.pid)
    proc.send_signal(signal.SIGTERM)
    text, _ = proc.communicate(timeout=60)
    assert proc.returncode == 128 + signal.SIGTERM, text
    assert "stopped by SIGTERM" in text
    kept = len(_done(out))
    summary = pd.read_csv(out / "summary.csv")
    assert 1 <= len(summary) == kept < 6 and (summary["status"] == "ok").all()
    assert not any(_alive(w) for w in workers)  # no orphan workers
    proc = _start(out, "--episodes", "6")
    text, _ = proc.communicate(timeout=300)
    assert proc.returncode == 0, text
    statuses = pd.read_csv(out / "summary.csv")["status"].tolist()
    assert statuses.count("ok (kept)") == kept and len(statuses) == 6


def test_ctrl_c_of_a_serial_run_stops_it_with_a_summary(tmp_path):
    out = tmp_path / "c"
    proc = _start(out, "--episodes", "5", "--workers", "1")
    _wait_for(lambda: _done(out), 180, "a finished episode")
    proc.send_signal(signal.SIGINT)
    text, _ = proc.communicate(timeout=60)
    assert proc.returncode == 128 + signal.SIGINT, text
    assert "Traceback" not in text and "stopped by SIGINT" in text
    summary = pd.read_csv(out / "summary.csv")
    assert (summary["status"] == "ok").all() and len(summary) == len(_done(out)) < 5


@pytest.mark.slow
def test_kill_9_of_the_main_process_takes_the_workers_and_loses_no_finished_episode(tmp_path):
    out = tmp_path / "m"
    proc = _start(out, "--episodes", "6")
    _wait_for(lambda: _done(out), 180, "a finished episode")
    workers = _children(proc.pid)
    proc.kill()
    proc.communicate(timeout=30)
    _wait_for(lambda: not any(_alive(w) for w in workers), 10, "the workers to die")
    kept = len(_done(out))
    proc = _start(out, "--episodes", "6")
    text, _ = proc.communicate(timeout=300)
    assert proc.returncode == 0, text
    statuses = pd.read_csv(out / "summary.csv")["status"].tolist()
    assert statuses.count("ok (kept)") >= kept and len(statuses) == 6
    assert not list((out / "episodes").glob(".*.part"))
