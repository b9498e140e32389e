"""Campaigns on Ray (`--ray`, quadfail_eval/cluster.py) on a local 2-worker cluster: the same per-run
metrics as a local run in any batch size, the same comparison table and DP table, a worker killed
mid-batch costs a retry of that batch only, a failing task names its batch, Ctrl-C cancels the rest;
and without `--ray` nothing imports Ray.

One cluster for the module (starting one takes seconds); the scenarios are small and short.
"""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import threading
import time
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest
import yaml

from quadfail_core.scenario import load_scenario
from quadfail_eval.cluster import Batch, BatchError, Cluster, Cost, fly_scenarios, run_scenario_on
from quadfail_eval.compare import format_markdown, load_suite, run_suite
from quadfail_eval.runner import run_scenario

REPO = Path(__file__).resolve().parent.parent


def _ray_env() -> dict[str, str]:
    return {**os.environ, "PYTHONPATH": os.pathsep.join([str(REPO), os.environ.get("PYTHONPATH", "")])}


@pytest.fixture(scope="module")
def cluster():
    c = Cluster(num_cpus=2, progress=False)
    try:
        c.__enter__()
        yield c
    finally:
        c.__exit__(None, None, None)


def metrics_json(runs) -> str:
    return json.dumps([r.to_dict() for r in runs])


def processes_named(fragment: str) -> list[int]:
    """PIDs whose command line (a Ray worker's: ray::TASK_NAME while it runs the task) holds `fragment`."""
    found = []
    for entry in os.listdir("/proc"):
        if entry.isdigit():
            try:
                cmdline = Path(f"/proc/{entry}/cmdline").read_bytes()
            except OSError:
                continue
            if fragment.encode() in cmdline:
                found.append(int(entry))
    return found


def test_without_ray_nothing_imports_ray():
    code = ("import sys; from quadfail_cli.main import main; "
            "rc = main(['eval', 'nominal', '--runs', '2', '--duration', '0.2', '--trace-runs', '1']); "
            "print('RAY' if 'ray' in sys.modules or 'quadfail_eval.cluster' in sys.modules else 'NO RAY', rc)")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, env=_ray_env(), timeout=120)
    assert out.stdout.strip().splitlines()[-1] == "NO RAY 0", out.stdout + out.stderr


def test_per_run_metrics_are_the_same_locally_on_ray_and_in_any_batch_size(cluster):
    # wind with turbulence, sensor noise, every plant parameter uncertain: all drawn per run
    sc = load_scenario("realistic/wind6").with_overrides(runs=7, duration_s=2.0)
    local = run_scenario(sc, "dp", trace_runs=2)
    parts = [r for a, b in ((0, 3), (3, 4), (4, 7))
             for r in run_scenario(sc.with_overrides(runs=b - a), "dp", trace_runs=1, first_run=a).runs]
    assert [r.run for r in parts] == list(range(7))
    assert metrics_json(parts) == metrics_json(local.runs)
    for batch_runs in (3, 7):
        cluster.batch_runs = batch_runs
        flown = run_scenario_on(cluster, sc, "dp", trace_runs=2)
        assert metrics_json(flown.runs) == metrics_json(local.runs), batch_runs
        assert np.array_equal(flown.trace.state[:5], local.trace.state[:5])  # the first batch's trace


def test_compare_on_ray_gives_the_same_table(cluster, tmp_path):
    path = tmp_path / "s.yaml"
    path.write_text(yaml.safe_dump({
        "name": "s", "controllers": ["baseline", "relaxed-hover"], "success": {"altitude_m": 1.0, "hold_m": 3.0},
        "groups": [{"name": "random", "scenarios": ["random_1000"]},
                   {"name": "detected", "scenarios": ["detection/total_loss_rotor2"]},
                   {"name": "f450", "scenarios": ["realistic/f450"]}]}))  # relaxed-hover refuses the f450
    suite = load_suite(path)
    quiet = lambda *_: None  # noqa: E731
    local, _ = run_suite(suite, tmp_path / "local", echo=quiet, duration_s=1.0, runs=3)
    cluster.batch_runs = 2
    flown, first = run_suite(suite, tmp_path / "ray", echo=quiet, duration_s=1.0, runs=3, cluster=cluster)
    assert format_markdown(suite, flown) == format_markdown(suite, local)
    assert (tmp_path / "ray" / "s.md").read_text() == (tmp_path / "local" / "s.md").read_text()
    strip = lambda cells: [{k: v for k, v in vars(c).items() if k != "wall_s"} for c in cells]  # noqa: E731
    assert strip(flown) == strip(local)
    assert [c.refused is not None for c in flown] == [False, False, False, False, False, True]
    assert first["baseline"].trace.state.shape[1] == 1


def test_dp_build_on_ray_is_bit_identical(cluster):
    from quadfail_controller.dp.build import BuildConfig, build_table
    from quadfail_core.vehicle import load_vehicle

    # the transitions are the part on Ray; a few backups of value iteration are enough to compare
    vehicle, config = load_vehicle("hummingbird"), replace(BuildConfig.small(), max_backups=5)
    local = build_table(vehicle, 4, config, progress=False)
    before = cluster.cost.tasks
    flown = build_table(vehicle, 4, config, progress=False, mapper=cluster.map_spans, chunk_runs=15_000)
    assert cluster.cost.tasks - before == 5  # 12005 points x 5 actions in chunks of 3000 points
    assert local.arrays.keys() == flown.arrays.keys()
    for key in local.arrays:
        assert local.arrays[key].dtype == flown.arrays[key].dtype
        assert np.array_equal(local.arrays[key], flown.arrays[key]), key
    assert {**local.meta, "build": None} == {**flown.meta, "build": None}


def test_a_worker_killed_mid_batch_costs_a_retry_of_that_batch_only(cluster):
    sc = load_scenario("random_1000").with_overrides(runs=6, duration_s=20.0)
    local = run_scenario(sc, "baseline", trace_runs=1)
    killed: list[int] = []
    stop = threading.Event()

    def kill_one_worker():  # SIGKILL the first worker seen flying a batch of this scenario
        while not stop.is_set() and not killed:
            for pid in processes_named("ray::random_1000#"):
                os.kill(pid, signal.SIGKILL)
                killed.append(pid)
                break
            time.sleep(0.01)

    killer = threading.Thread(target=kill_one_worker)
    killer.start()
    cluster.batch_runs, cluster.cost = 2, Cost()
    try:
        [(flown, _)] = fly_scenarios(cluster, [(sc, "baseline", 1)])
    finally:
        stop.set()
        killer.join()
    assert len(killed) == 1
    assert metrics_json(flown.runs) == metrics_json(local.runs)  # every run once, in order
    assert killed[0] not in {pid for _, pid in cluster.cost.shares}  # its batch was flown again elsewhere
    assert cluster.cost.tasks == 3 and sum(s.runs for s in cluster.cost.shares.values()) == 6


def test_a_failing_task_names_its_batch_and_run_range(cluster):
    # divmod(a, b) returns (value, "vehicle-steps"); divmod(1, 0) raises in the worker
    batches = [Batch("s", 0, 0, 4), Batch("s", 1, 4, 3), Batch("s", 2, 7, 2)]
    assert cluster.map(divmod, [(7, 2), (9, 4), (5, 5)], batches) == [3, 2, 1]
    with pytest.raises(BatchError, match=r"^s: batch 1 \(runs 4\.\.6\) failed: ZeroDivisionError: integer division"):
        cluster.map(divmod, [(7, 2), (1, 0), (5, 5)], batches)


def test_ctrl_c_cancels_the_outstanding_tasks(tmp_path):
    cmd = [sys.executable, "-m", "quadfail_cli.main", "eval", "random_1000", "--controller", "baseline",
           "--runs", "40", "--duration", "60", "--ray", "--batch-runs", "2"]
    proc = subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, env=_ray_env(),
                            cwd=tmp_path)
    try:
        deadline = time.monotonic() + 120
        while not processes_named("ray::random_1000#") and time.monotonic() < deadline and proc.poll() is None:
            time.sleep(0.05)
        assert proc.poll() is None, proc.communicate()
        proc.send_signal(signal.SIGINT)
        out, err = proc.communicate(timeout=60)
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.communicate()
    assert proc.returncode == 130, out + err
    assert "cancelled" in err and "outstanding task(s)" in err and "interrupted" in err
    assert "ray:" not in out  # no cost report: the campaign did not finish
    time.sleep(1.0)
    assert not processes_named("ray::random_1000#")  # its workers went with its cluster
