"""Emergency landing: the landing target's ramp, `set_target` on every controller, and touchdowns
flown the way `quadfail eval` flies (batch plant, wire round trip, fault schedule)."""

from dataclasses import replace

import numpy as np
import pytest

from quadfail_controller.base import Observation
from quadfail_controller.landing import Landing, LandingProfile
from quadfail_controller.registry import make_controller
from quadfail_core.scenario import load_scenario, plant_vehicle
from quadfail_core.state import INDEX, PHI, THETA, ZN
from quadfail_core.target import Target
from quadfail_core.wire import observation_from_state, wire_time
from quadfail_sim.noise import SensorNoise
from quadfail_sim.simulator import GROUND, TUMBLED, BatchSimulator

HOVER_M = 20.0  # the hover the landings start from (lower than the nominal 100 m, to keep the test short)
MAX_TOUCHDOWN_MPS = 1.0
MAX_TILT_DEG = 30.0  # tilt of body z from vertical at contact; measured: dp ~0.05 deg, ddpg ~6 deg


def hover_scenario(name: str = "nominal", runs: int = 1, rotor_lost: bool = True, altitude_m: float = HOVER_M):
    """`name`'s initial conditions and fault, hovering at altitude_m; no fault for a healthy vehicle."""
    sc = load_scenario(name)
    state = sc.initial_state.copy()
    state[ZN] = -altitude_m
    sc = replace(sc, runs=runs, target=Target(altitude_m), initial_state=state)
    return sc if rotor_lost else replace(sc, faults=())


def fly(sc, controller, duration_s: float, target_of_time=None):
    """Fly sc's runs with `controller` as the runner does; from each period on where
    target_of_time(t) is not None, the controller is handed that target before it acts.
    Returns the simulator at the end (its termination, touchdown and state)."""
    vehicle = plant_vehicle(sc)
    controller = make_controller(controller, vehicle, sc.target) if isinstance(controller, str) else controller
    n, period = sc.runs, sc.control_period_s
    sim = BatchSimulator(vehicle, n, step_s=sc.sim_step_s)
    rotor_speed = None if sc.initial_rotor_speed_radps is None else np.tile(sc.initial_rotor_speed_radps, (n, 1))
    sim.reset(np.stack([sc.initial_state_of(i) for i in range(n)]), rotor_speed)
    controller.reset(n)
    noise = SensorNoise(sc.sensor_noise_std, sc.seed, n)
    for k in range(round(duration_s / period)):
        time_s = k * period
        health = sc.schedule.health_at(time_s)
        sim.set_effectiveness(np.tile(health, (n, 1)))
        obs = Observation(time_s=wire_time(time_s), state=observation_from_state(noise.apply(sim.state)),
                          rotor_health=np.tile(health, (n, 1)) if sc.controller_knows_fault else None)
        target = target_of_time(time_s) if target_of_time is not None else None
        if target is not None:
            controller.set_target(target)
        sim.step(controller.act(obs, period), period)
        if not sim.active.any():
            break
    return sim


def tilt_deg(state: np.ndarray) -> np.ndarray:
    """Angle between body z and the vertical [deg]: cos = cos(phi) cos(theta)."""
    return np.degrees(np.arccos(np.clip(np.cos(state[:, PHI]) * np.cos(state[:, THETA]), -1.0, 1.0)))


# --- the ramp ------------------------------------------------------------------------------------------

@pytest.mark.parametrize("start_m", [100.0, 20.0, 3.0, -5.0])
def test_target_ramps_at_the_profile_rate_and_stops_at_its_floor(start_m):
    profile = LandingProfile(descent_rate_mps=1.5, flare_altitude_m=4.0, final_rate_mps=0.4, floor_altitude_m=-1.5)
    start = Target(start_m, x_m=3.0, y_m=-2.0, yaw_rad=0.7)
    landing = Landing(start, start_time_s=7.0, profile=profile)
    dt = 0.01
    times = np.arange(0.0, 7.0 + profile.duration_s(max(start_m, 0.0)) + 30.0, dt)
    targets = [landing.target_at(t) for t in times]
    altitude = np.array([t.altitude_m for t in targets])
    assert all((t.x_m, t.y_m, t.yaw_rad) == (3.0, -2.0, 0.7) for t in targets)
    assert np.all(altitude[times < 7.0] == start_m)  # nothing moves before the landing starts
    rate = -np.diff(altitude) / dt
    assert np.all(rate >= -1e-9)  # never climbs
    starts_above_flare = altitude[:-1] > profile.flare_altitude_m
    assert np.all(rate[starts_above_flare] <= profile.descent_rate_mps + 1e-9)
    assert np.all(rate[~starts_above_flare] <= profile.final_rate_mps + 1e-9)  # slower near the ground
    assert altitude.min() == min(start_m, profile.floor_altitude_m)
    if start_m > profile.floor_altitude_m:
        assert altitude[-1] == profile.floor_altitude_m
        if start_m > profile.flare_altitude_m:  # it really descends at the full rate up there
            descending = (altitude[1:] > profile.flare_altitude_m) & (times[:-1] > 7.0 + 0.5 * dt)
            assert np.allclose(rate[descending], profile.descent_rate_mps)
        passes_ground = times[np.argmax(altitude <= 0.0)]
        assert passes_ground - 7.0 == pytest.approx(profile.duration_s(start_m), abs=1.5 * dt)


def test_profile_refuses_nonsense():
    with pytest.raises(ValueError, match="positive"):
        LandingProfile(descent_rate_mps=0.0)
    with pytest.raises(ValueError, match="floor"):
        LandingProfile(flare_altitude_m=-3.0, floor_altitude_m=-2.0)
    with pytest.raises(ValueError, match="ground"):
        LandingProfile(floor_altitude_m=0.0)  # a target that stops above the ground never lands


# --- set_target ----------------------------------------------------------------------------------------

@pytest.mark.parametrize("name", ["baseline", "dp", "ddpg", "dp-paper"])
def test_set_target_flies_as_a_controller_built_for_that_target(name):
    """set_target(t) leaves a controller computing exactly what one constructed for t computes."""
    sc = hover_scenario(runs=2)
    vehicle = plant_vehicle(sc)
    new = Target(17.0, x_m=1.0, y_m=-0.5, yaw_rad=0.4)
    moved, built = make_controller(name, vehicle, sc.target), make_controller(name, vehicle, new)
    moved.reset(2)
    built.reset(2)
    moved.set_target(new)
    assert moved.target == new
    rng = np.random.default_rng(3)
    for k in range(3):
        state = np.tile(sc.initial_state, (2, 1)) + rng.normal(0.0, 0.05, (2, 12))
        for health in (np.ones((2, 4)), np.array([[1.0, 1.0, 1.0, 0.0]] * 2)):  # baseline part, fault part
            obs = Observation(0.01 * k, observation_from_state(state), health)
            np.testing.assert_array_equal(moved.act(obs, 0.01), built.act(obs, 0.01))


def test_set_target_keeps_the_baseline_altitude_integral():
    sc = hover_scenario(rotor_lost=False)
    controller = make_controller("baseline", plant_vehicle(sc), sc.target)
    fly(sc, controller, 3.0, lambda t: Target(HOVER_M - 2.0))  # a step down winds the integrator
    integral = controller.altitude_error_integral.copy()
    assert np.all(integral != 0.0)
    controller.set_target(Target(HOVER_M + 5.0))
    np.testing.assert_array_equal(controller.altitude_error_integral, integral)


@pytest.mark.parametrize("name, rotor_lost", [("baseline", False), ("dp", True), ("ddpg", True)])
@pytest.mark.parametrize("new_altitude_m", [HOVER_M - 6.0, HOVER_M + 4.0])
def test_set_target_moves_the_hold_altitude(name, rotor_lost, new_altitude_m):
    """Hover at 20 m (rotor 4 lost for dp and ddpg), then told a new altitude at 10 s: it goes there and stays."""
    sc = hover_scenario(rotor_lost=rotor_lost)
    vehicle = plant_vehicle(sc)
    controller = make_controller(name, vehicle, sc.target)
    new = Target(new_altitude_m)
    sim = fly(sc, controller, 40.0, lambda t: new if t >= 10.0 else None)
    assert sim.active.all()
    assert -sim.state[0, ZN] == pytest.approx(new_altitude_m, abs=0.3)
    if name == "baseline":  # the only one that holds x, y and heading too
        baseline = make_controller(name, vehicle, sc.target)
        moved = Target(new_altitude_m, x_m=2.0, y_m=-1.0, yaw_rad=0.5)
        sim = fly(sc, baseline, 30.0, lambda t: moved if t >= 5.0 else None)
        np.testing.assert_allclose(sim.state[0, [INDEX["Xn"], INDEX["Yn"], INDEX["psi"]]], [2.0, -1.0, 0.5], atol=0.05)


# --- landing -------------------------------------------------------------------------------------------

@pytest.mark.parametrize("name, rotor_lost", [("dp", True), ("ddpg", True), ("baseline", False)])
@pytest.mark.parametrize("scenario, landing_at_s", [("nominal", 15.0), ("random_1000", 3.0)])
def test_landing_touches_down_slowly_and_upright(name, rotor_lost, scenario, landing_at_s):
    """From a hover (the nominal one, or recovering from random_1000's disturbed states: the landing
    starts 3 s after the failure), every run touches down at <= 1 m/s, upright, none tumbles."""
    runs = 1 if scenario == "nominal" else 8
    sc = hover_scenario(scenario, runs=runs, rotor_lost=rotor_lost)
    profile = LandingProfile()
    landing = Landing(sc.target, landing_at_s, profile)
    descent_s = profile.duration_s(HOVER_M)
    sim = fly(sc, name, landing_at_s + descent_s + 20.0, lambda t: landing.target_at(t) if t >= landing_at_s else None)
    assert not np.any(sim.termination == TUMBLED)
    assert np.all(sim.termination == GROUND)
    touchdown = sim.touchdown
    assert np.all(touchdown.vertical_speed_mps <= MAX_TOUCHDOWN_MPS)
    assert np.all(touchdown.vertical_speed_mps > 0.0)
    assert np.all(tilt_deg(sim.state) <= MAX_TILT_DEG)
    # it came down with its target, neither dropping early nor hanging above the ground
    assert np.all(touchdown.time_s >= landing_at_s + descent_s - 2.0)
    assert np.all(touchdown.time_s <= landing_at_s + descent_s + 10.0)
