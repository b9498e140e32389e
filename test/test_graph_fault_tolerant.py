"""The fault-tolerant controllers in the ROS 2 graph, across processes, in lockstep."""

import threading

import numpy as np
import pytest
import yaml
from graph_helpers import set_parameter_at

from quadfail_bag.flight_record import load_flight_record
from quadfail_core.paths import scenarios_dir
from quadfail_core.scenario import load_scenario
from quadfail_ros.bringup import fly, load_flight

BAND_M = 2.0
SETTLE_S = 10.0


def nominal_for(tmp_path, seconds: float, controller: str):
    data = yaml.safe_load((scenarios_dir() / "nominal.yaml").read_text())
    data.update(name=f"graph_{controller}_{seconds:g}s", duration_s=seconds, controller=controller)
    path = tmp_path / "scenario.yaml"
    path.write_text(yaml.safe_dump(data))
    return path


def altitude_after(flight_dir, path, settle_s=SETTLE_S):
    result, counts = load_flight(load_scenario(path), flight_dir / "trajectory.npz", "graph")
    t, altitude = result.trace.time_s, -result.trace.state[:, 0, 11]
    return result.runs[0], altitude[t >= settle_s], counts


@pytest.mark.parametrize("controller", ["dp", "ddpg"])
def test_shipped_controller_holds_altitude_for_120_s_in_the_graph(tmp_path, controller):
    path = nominal_for(tmp_path, 120.0, controller)
    flight = fly(str(path), run_dir=tmp_path / "run", record=False, echo=lambda *_: None)
    assert flight.ok, flight.problems
    run, altitude, counts = altitude_after(tmp_path / "run", path)
    assert run.success and run.hover_time_s == 120.0
    assert len(altitude) > 10000
    assert np.all(np.abs(altitude - 100.0) <= BAND_M), (altitude.min(), altitude.max())
    assert counts["accepted"] == 12000 and counts["rejected"] == 0 and counts["failsafe_entries"] == 0


def test_swap_from_dp_to_ddpg_while_flying_keeps_the_altitude(tmp_path):
    path = nominal_for(tmp_path, 120.0, "dp")
    done: list = []
    swapper = threading.Thread(target=set_parameter_at, args=(30.0, "controller", "controller", "ddpg", done))
    swapper.start()
    try:
        flight = fly(str(path), run_dir=tmp_path / "run", echo=lambda *_: None)
    finally:
        swapper.join(timeout=60)
    assert flight.ok, flight.problems
    assert done and done[0].successful, done
    record = load_flight_record(flight.bag)
    assert [(old, new) for _, old, new in record.switches] == [("dp", "ddpg")]
    switch_time = record.switches[0][0]
    assert 30.0 <= switch_time < 40.0, "the swap lands mid-flight, at the next period after the request"
    assert len(record.command) == len(record.state) == 12000  # no period skipped
    run, altitude, _ = altitude_after(tmp_path / "run", path)
    assert run.success and np.all(np.abs(altitude - 100.0) <= BAND_M), (altitude.min(), altitude.max())
