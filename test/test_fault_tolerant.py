"""The fault-tolerant base (`fault_tolerant.py`): one lost-rotor rule for dp, ddpg and relaxed-hover,
the same rule as each of theirs before it on every health a shipped scenario can tell; the baseline
flies exactly the periods in which a vehicle lost no rotor; a rotor a DP table does not cover stops
the step before anything flies."""

from __future__ import annotations

import math

import numpy as np
import pytest

from quadfail_controller.base import Observation
from quadfail_controller.dp.policy import DPController
from quadfail_controller.dp.table import TableError
from quadfail_controller.fault_tolerant import LOST_BELOW, lost_rotors
from quadfail_controller.registry import make_controller
from quadfail_core.paths import scenarios_dir
from quadfail_core.scenario import load_scenario
from quadfail_core.state import ZN
from quadfail_core.target import Target
from quadfail_core.vehicle import load_vehicle


# The rules each controller applied before the base, as they were written.
def dp_rule(h):  # dp/kernels.dp_act
    lost = 0
    for i in range(1, 4):
        if h[i] < h[lost]:
            lost = i
    return lost if h[lost] < 0.5 else -1


def ddpg_rule(h):  # ddpg_policy._failed_rotors
    worst, at = 2.0, -1
    for i in range(4):
        if h[i] < worst:
            worst, at = h[i], i
    return at if worst < 0.5 else -1


def relaxed_hover_rule(h):  # relaxed_hover/policy._lost_rotors
    weakest, lowest = -1, 0.5
    for i in range(4):
        if h[i] < lowest:
            weakest, lowest = i, h[i]
    return weakest


def dp_paper_rule(h):  # dp_paper.PaperDPController.act
    worst = int(np.argmin(h))
    return worst if h[worst] < 0.5 else -1


RULES = (dp_rule, ddpg_rule, relaxed_hover_rule, dp_paper_rule)


def shipped_health_rows() -> np.ndarray:
    """Every health row a shipped scenario tells its controller: at t = 0 and at each fault."""
    rows = []
    for path in sorted(scenarios_dir().rglob("*.yaml")):
        sc = load_scenario(path)
        for t in [0.0, *(f.time_s for f in sc.faults)]:
            rows.append(sc.schedule.health_at(t))
    return np.array(rows)


HAND_MADE = np.array([[1, 1, 1, 1], [1, 1, 1, 0], [0, 0, 1, 1], [0.3, 1, 1, 0.3], [0.3, 0.4, 1, 1], [1, 0.4, 0.3, 1],
                      [1, 1, 1, 0.5], [1, 1, 0.5, 0.2], [0.49, 0.49, 1, 1], [0.0, 0.0, 0.0, 0.0], [0.9, 0.8, 0.7, 0.6],
                      [1, 1, 1, 0.499999], [1, 1, 1, 1.5], [-1, 1, 1, 1]], dtype=float)


@pytest.mark.parametrize("rule", RULES, ids=lambda r: r.__name__)
def test_one_rule_equals_each_old_one_on_the_shipped_scenarios_and_ties(rule):
    rows = np.concatenate([shipped_health_rows(), HAND_MADE])
    assert (rows < 1.0).any(axis=1).sum() > 40  # the scenarios do tell of faults
    np.testing.assert_array_equal(lost_rotors(rows), [rule(h) for h in rows])


def test_the_one_rule_where_they_differed_a_nan_is_no_reading():
    """dp's kernel started from rotor 1 and compared against it, so a NaN health of rotor 1 hid every
    lost rotor (and dp-paper's argmin stopped at the first NaN); ddpg and relaxed-hover skipped NaNs.
    The base skips them: an unknown health is not a lost rotor, and does not hide one."""
    rows = np.array([[np.nan, 1, 1, 0.2], [1, np.nan, 0.2, 1], [np.nan, 1, 1, 1]])
    np.testing.assert_array_equal(lost_rotors(rows), [3, 2, -1])
    assert [dp_rule(h) for h in rows] == [-1, 2, -1] and [ddpg_rule(h) for h in rows] == [3, 2, -1]
    assert LOST_BELOW == 0.5


@pytest.fixture(scope="module")
def vehicle():
    return load_vehicle("hummingbird")


def hover(n: int) -> np.ndarray:
    state = np.zeros((n, 12))
    state[:, ZN] = -99.0  # 1 m low: the baseline's altitude integrator moves
    return state


@pytest.mark.parametrize("name", ["dp", "ddpg", "relaxed-hover"])
def test_the_baseline_flies_only_the_periods_in_which_a_vehicle_lost_no_rotor(vehicle, name):
    ctrl = make_controller(name, vehicle, Target(100.0))
    ctrl.reset(2)
    all_lost = np.array([[1.0, 1.0, 1.0, 0.0], [0.0, 1.0, 1.0, 1.0]])
    ctrl.act(Observation(0.0, hover(2), all_lost), 0.01)
    ctrl.act(Observation(0.01, hover(2), None), 0.01)  # not told: rotor 4 taken as lost
    assert np.all(ctrl.baseline.altitude_error_integral == 0.0)
    out = ctrl.act(Observation(0.02, hover(2), np.array([[1.0, 1.0, 1.0, 1.0], [0.0, 1.0, 1.0, 1.0]])), 0.01)
    assert ctrl.baseline.altitude_error_integral[0, 0] != 0.0
    assert out[1, 0] == 0.0 or name == "ddpg"  # the lost rotor is stopped (ddpg: commanded to its minimum)
    ctrl.act(Observation(0.03, hover(3), np.ones((3, 4))), 0.01)  # a batch of another size starts afresh
    assert ctrl.baseline.altitude_error_integral.shape == (3, 1)


def test_a_rotor_the_table_does_not_cover_stops_the_step_before_anything_flies(vehicle):
    ctrl = DPController(vehicle, Target(100.0))
    ctrl.frames = {4: ctrl.frames[4]}  # as a table built for rotor 4 of an asymmetric vehicle would cover
    ctrl.reset(3)
    health = np.array([[1.0, 1.0, 1.0, 1.0], [1.0, 0.0, 1.0, 1.0], [0.0, 1.0, 1.0, 1.0]])
    with pytest.raises(TableError, match=r"covers rotors \[4\].*not rotor 2"):
        ctrl.act(Observation(0.0, hover(3), health), 0.01)
    assert np.all(ctrl.baseline.altitude_error_integral == 0.0)


def test_weakened_rotors_are_spun_up_in_the_nominal_branch(vehicle):
    ctrl = make_controller("dp", vehicle, Target(100.0))
    base = make_controller("baseline", vehicle, Target(100.0))
    ctrl.reset(1)
    base.reset(1)
    out = ctrl.act(Observation(0.0, hover(1), np.array([[1.0, 1.0, 0.64, 1.0]])), 0.01)
    nominal = base.act(Observation(0.0, hover(1)), 0.01)
    assert out[0, 2] == pytest.approx(nominal[0, 2] / math.sqrt(0.64))
    np.testing.assert_array_equal(out[0, [0, 1, 3]], nominal[0, [0, 1, 3]])
