"""Re-simulation and reports from recorded bags."""

import numpy as np
import pytest
from rosbags.highlevel import AnyReader
from rosbags.typesys import Stores, get_typestore

from quadfail_bag.flight_record import NotABagError, load_flight_record
from quadfail_bag.report import report
from quadfail_bag.resim import resim
from quadfail_controller.base import Controller
from quadfail_controller.registry import available_controllers, register
from quadfail_ros.bringup import fly

SCENARIO = """
name: resim_test
vehicle: hummingbird
controller: baseline
duration_s: 8
control_rate_hz: 100
target: {altitude_m: 30.0}
initial_state: {Zn: -30.0, V: 1.0, theta: 0.1}
faults:
  - {rotor: 3, time_s: 4.0, effectiveness: 0.8}
sensor_noise_std: {P: 0.01, Zn: 0.05}
seed: 3
transient_s: 2
"""


if "test_hover_speed" not in available_controllers():
    @register("test_hover_speed")
    class HoverSpeed(Controller):
        """Every rotor at the four-rotor hover speed, whatever happens: a counterfactual that drifts."""

        def reset(self, n):
            pass

        def act(self, obs, period_s):
            return np.full((len(obs.state), 4), self.vehicle.hover_rotor_speed_radps)


@pytest.fixture(scope="module")
def recorded(tmp_path_factory):
    folder = tmp_path_factory.mktemp("resim")
    scenario = folder / "resim_test.yaml"
    scenario.write_text(SCENARIO)
    flight = fly(str(scenario), run_dir=folder / "run", echo=lambda *_: None)
    assert flight.ok, flight.problems
    return flight


def read_states(bag):
    with AnyReader([bag], default_typestore=get_typestore(Stores.ROS2_JAZZY)) as reader:
        conns = [c for c in reader.connections if c.topic == "/quadfail/state"]
        return [reader.deserialize(raw, c.msgtype).pose.pose.position.z for c, _, raw in reader.messages(conns)]


def test_resim_reproduces_the_recorded_states(recorded, tmp_path):
    out = tmp_path / "again"
    r = resim(recorded.bag, out=out)
    assert len(r.state) == len(r.record.state) == 800
    assert r.max_state_difference is not None and r.max_state_difference <= 1e-9
    assert np.array_equal(read_states(out), read_states(recorded.bag))


def test_resim_with_another_controller_records_a_different_valid_bag(recorded, tmp_path):
    out = tmp_path / "counterfactual"
    r = resim(recorded.bag, controller="test_hover_speed", out=out)
    assert r.max_state_difference is None  # not comparable: another controller
    z_new, z_old = read_states(out), read_states(recorded.bag)
    assert z_new[0] == z_old[0]  # same start
    assert 0 < len(z_new) <= len(z_old)  # it may reach the ground sooner
    assert max(abs(a - b) for a, b in zip(z_new, z_old, strict=False)) > 0.1  # a different flight (it may be shorter)
    assert load_flight_record(out).controller == "test_hover_speed"


def test_report_computes_eval_metrics_and_plots(recorded, tmp_path):
    [result] = report([recorded.bag], tmp_path, echo=lambda *_: None)
    run = result.runs[0]
    assert run.success and run.hover_time_s == pytest.approx(8.0)
    low, high = run.altitude_band_m
    assert 29.0 < low < high < 31.0
    assert (tmp_path / "bag_report.png").read_bytes()[:4] == b"\x89PNG"
    assert (tmp_path / "bag_report.json").exists()


def test_report_compares_two_bags(recorded, tmp_path):
    other = tmp_path / "counterfactual"
    resim(recorded.bag, controller="test_hover_speed", out=other)
    results = report([recorded.bag, other], tmp_path, echo=lambda *_: None)
    assert len(results) == 2 and (tmp_path / "comparison.png").exists()
    assert results[0].runs[0].success != results[1].runs[0].success or \
        results[0].runs[0].horizontal_drift_m != results[1].runs[0].horizontal_drift_m


def test_not_a_bag_is_refused(tmp_path):
    with pytest.raises(NotABagError, match=r"no .mcap"):
        load_flight_record(tmp_path)
    fake = tmp_path / "x.mcap"
    fake.write_bytes(b"not an mcap file at all")
    with pytest.raises(NotABagError, match="not an MCAP file"):
        load_flight_record(fake)
