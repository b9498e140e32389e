"""The relaxed-hover controller (Mueller & D'Andrea): equilibrium, linear design, flight, landing, interface."""

import math

import numpy as np
import pytest

from quadfail_controller.base import Observation
from quadfail_controller.baseline import BaselineController
from quadfail_controller.registry import available_controllers, make_controller
from quadfail_controller.relaxed_hover.design import design_attitude, discrete_closed_loop
from quadfail_controller.relaxed_hover.equilibrium import EquilibriumError, solve_equilibrium
from quadfail_controller.relaxed_hover.lqr import care, lqr_gain
from quadfail_controller.relaxed_hover.model import RotationalModel
from quadfail_controller.relaxed_hover.policy import RelaxedHoverController
from quadfail_core.faults import RotorFault
from quadfail_core.kinematics import rotation_body_to_ned
from quadfail_core.scenario import load_scenario
from quadfail_core.state import XN, YN, ZN
from quadfail_core.target import Target
from quadfail_core.vehicle import load_vehicle
from quadfail_core.wire import observation_from_state
from quadfail_eval.runner import run_scenario
from quadfail_sim.dynamics import derivative, pack_vehicle
from quadfail_sim.simulator import GROUND, BatchSimulator


@pytest.fixture(scope="module")
def controller(vehicle):
    return RelaxedHoverController(vehicle, Target(altitude_m=100.0))


def equilibrium_plant_state(eq):
    """The 16-number plant state in the relaxed hover: rates w_bar, velocity v_bar, n_bar pointing up."""
    x = np.zeros(16)
    x[0:3], x[3:6] = eq.velocity, eq.omega
    n = eq.primary_axis  # = C^T (0, 0, -1) = (sin theta, -sin phi cos theta, -cos phi cos theta)
    x[7] = math.asin(n[0])
    x[6] = math.atan2(-n[1], -n[2])
    x[12:16] = eq.rotor_speed
    return x


@pytest.mark.parametrize("rotor", [1, 2, 3, 4])
def test_equilibrium_balances_the_model_and_the_plant(vehicle, rotor):
    model = RotationalModel.from_vehicle(vehicle)
    eq = solve_equilibrium(model, rotor, 0.5, vehicle.rotor_speed_max_radps)
    assert np.max(np.abs(eq.residual)) < 1e-10  # (R1) moments [N m] and (R2) force [N]
    # spins about the primary axis, which points up the thrust side; the lost rotor carries nothing
    assert np.allclose(np.cross(eq.omega, eq.primary_axis), 0.0, atol=1e-12)
    assert eq.primary_axis[2] < -0.9 and abs(np.linalg.norm(eq.primary_axis) - 1.0) < 1e-12
    assert eq.static_thrust[rotor - 1] == 0.0 and eq.rotor_speed[rotor - 1] == 0.0
    a, b = eq.roles.beside
    assert eq.static_thrust[a] == eq.static_thrust[b]
    assert eq.static_thrust[eq.roles.opposite] == pytest.approx(0.5 * eq.static_thrust[a])
    # the lost rotor's and the opposite rotor's spin direction is the same: the neighbours' drag torque
    # turns the body the other way, r has the lost rotor's spin sign in FRD (spin +1 = clockwise = +z)
    assert np.sign(eq.omega[2]) == vehicle.rotor_spin[rotor - 1]
    assert 5.0 < abs(eq.spin_rate) < 30.0
    # the real plant (blade-element thrust, rotor drag, gyroscopics, body drag) agrees it is a steady motion
    dx = np.zeros(16)
    health = np.ones(4)
    health[rotor - 1] = 0.0
    derivative(equilibrium_plant_state(eq), eq.rotor_speed.copy(), health, pack_vehicle(vehicle), dx)
    assert np.max(np.abs(dx[3:6])) < 5e-3  # rad/s^2, against |w| ~ 13 rad/s (the plant's mu-fade is left out)
    assert np.max(np.abs(dx[0:3])) < 5e-3  # m/s^2: the circle's centripetal force is the thrust across n


def test_a_vehicle_too_heavy_for_three_rotors_has_no_relaxed_hover():
    x500 = load_vehicle("x500")
    with pytest.raises(EquilibriumError, match="above the motors"):
        solve_equilibrium(RotationalModel.from_vehicle(x500), 4, 0.5, x500.rotor_speed_max_radps)
    with pytest.raises(EquilibriumError, match=r"x500: .* cannot fly it on three rotors"):
        RelaxedHoverController(x500, Target())


def test_lqr_solves_the_double_integrator():
    a = np.array([[0.0, 1.0], [0.0, 0.0]])
    b = np.array([[0.0], [1.0]])
    x = care(a, b, np.eye(2), np.eye(1))
    assert np.allclose(x, [[math.sqrt(3.0), 1.0], [1.0, math.sqrt(3.0)]])  # known closed form
    assert np.allclose(lqr_gain(a, b, np.eye(2), np.eye(1)), [[1.0, math.sqrt(3.0)]])


@pytest.mark.parametrize("rotor", [1, 2, 3, 4])
def test_linearised_closed_loop_is_stable(vehicle, rotor):
    att = design_attitude(vehicle, rotor)
    # the open loop is not asymptotically stable (the axis precesses undamped about the spin)
    assert np.max(np.linalg.eigvals(att.a).real) > -0.1
    assert np.max(att.closed_loop_eigenvalues.real) < -0.5
    # as flown: 100 Hz zero-order hold, the slower (spin-down) motor lag between command and thrust
    z = discrete_closed_loop(att, 0.01, vehicle.motor_time_constant_down_s)
    assert np.max(np.abs(z)) < 0.999


@pytest.mark.parametrize("rotor", [4, 1])
def test_holds_position_and_altitude_after_a_rotor_loss(rotor):
    scenario = load_scenario("nominal").with_overrides(
        duration_s=120.0, faults=(RotorFault(rotor=rotor, time_s=0.0, effectiveness=0.0),))
    result = run_scenario(scenario, "relaxed-hover", trace_runs=1)
    run = result.runs[0]
    assert run.success and run.termination == "none"
    low, high = run.altitude_band_m  # after the 10 s transient
    assert 98.0 <= low <= high <= 102.0
    state = result.trace.state[:, 0]
    assert np.max(np.hypot(state[:, XN], state[:, YN])) < 2.0  # the target is (0, 0)
    late = result.trace.time_s > 60.0
    assert np.max(np.hypot(state[late, XN], state[late, YN])) < 0.2
    assert abs(np.median(state[late, 5])) > 5.0  # it does spin (the relaxed hover, not a yaw-held hover)


def test_lands_when_the_target_moves_down(vehicle):
    """Hover on three rotors at 20 m, then the target descends at 0.5 m/s into the ground."""
    ctrl = RelaxedHoverController(vehicle, Target(altitude_m=20.0))
    sim = BatchSimulator(vehicle, 1)
    state = np.zeros((1, 12))
    state[0, ZN] = -20.0
    sim.reset(state)
    health = np.array([[1.0, 1.0, 1.0, 0.0]])
    sim.set_effectiveness(health)
    ctrl.reset(1)
    period, start_s, rate = 0.01, 10.0, 0.5
    for k in range(round(90.0 / period)):
        t = k * period
        if t >= start_s:
            ctrl.set_target(Target(altitude_m=max(20.0 - rate * (t - start_s), -2.0)))
        cmd = ctrl.act(Observation(t, observation_from_state(sim.state), health), period)
        sim.step(cmd, period)
        if not sim.active[0]:
            break
    assert sim.termination[0] == GROUND
    assert sim.touchdown.time_s[0] > start_s + 30.0  # it came down with its target, not before
    assert 0.0 < sim.touchdown.vertical_speed_mps[0] <= 1.0
    # primary axis (the relaxed hover's n_bar, fixed in the body) within 30 deg of vertical at contact
    n_body = ctrl.attitude[3].equilibrium.primary_axis
    phi, theta, psi = sim.state[0, 6:9]
    up = rotation_body_to_ned(phi, theta, psi) @ n_body
    assert math.degrees(math.acos(-up[2])) < 30.0


def test_batch_equals_single_runs(vehicle, controller):
    rng = np.random.default_rng(3)
    states = np.zeros((3, 12))
    states[:, ZN] = -100.0
    states[:, 3:6] = rng.uniform(-0.5, 0.5, (3, 3))
    states[:, 6:8] = rng.uniform(-0.3, 0.3, (3, 2))
    health = np.array([[1.0, 1.0, 1.0, 0.0], [0.0, 1.0, 1.0, 1.0], [1.0, 1.0, 1.0, 1.0]])

    def fly(rows):
        sim = BatchSimulator(vehicle, len(rows))
        sim.reset(states[rows])
        sim.set_effectiveness(health[rows])
        controller.reset(len(rows))
        for k in range(100):
            cmd = controller.act(Observation(k * 0.01, observation_from_state(sim.state), health[rows]), 0.01)
            sim.step(cmd, 0.01)
        return sim.state.copy()

    together = fly([0, 1, 2])
    for i in range(3):
        assert np.array_equal(fly([i])[0], together[i])


def test_health_decides_the_law(vehicle, controller):
    state = np.zeros((2, 12))
    state[:, ZN] = -100.0
    obs = observation_from_state(state)
    controller.reset(2)
    healthy = controller.act(Observation(0.0, obs, np.ones((2, 4))), 0.01)
    baseline = BaselineController(vehicle, Target(altitude_m=100.0))
    baseline.reset(2)
    assert np.array_equal(healthy, baseline.act(Observation(0.0, obs), 0.01))
    # a detector's estimate: rotor 2 at 0.3 is lost (stopped). At rest (no spin yet) the static balance
    # also idles the opposite rotor 1, and the two beside the lost one (3, 4) carry the weight.
    controller.reset(2)
    lost = controller.act(Observation(0.0, obs, np.array([[1.0, 0.3, 1.0, 1.0]] * 2)), 0.01)
    assert np.all(lost[:, :2] == 0.0) and np.all(lost[:, 2:] > 0.0)
    # not told: rotor 4 is assumed lost (3 opposite; 1 and 2 beside)
    controller.reset(2)
    untold = controller.act(Observation(0.0, obs, None), 0.01)
    assert np.all(untold[:, 2:] == 0.0) and np.all(untold[:, :2] > 0.0)
    # a weakened rotor (0.8) is spun faster for the same thrust
    controller.reset(2)
    weak = controller.act(Observation(0.0, obs, np.array([[1.0, 1.0, 1.0, 0.8]] * 2)), 0.01)
    assert weak[0, 3] == pytest.approx(healthy[0, 3] / math.sqrt(0.8))


def test_registered(vehicle):
    assert "relaxed-hover" in available_controllers()
    assert isinstance(make_controller("relaxed-hover", vehicle, Target()), RelaxedHoverController)
