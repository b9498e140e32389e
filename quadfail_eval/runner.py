"""Batch evaluation: fly every run of a scenario at once, without DDS, with the nodes' controller code.

Each control period k (t = k T): the fault schedule sets rotor health; the controller gets exactly
what the controller node would decode from the wire (the state through the Odometry quaternion
round trip, plus sensor noise, and the stamp's time); the plant holds its command for T. Rotor
health reaches the controller as the scenario says: told (the schedule's), estimated by the fault
detector from the states and the commands it sent, or not at all. From `landing_at_s` on the target
descends (emergency landing). With `delay:` the controller at period k sees the measured state of
period k - d_s (the first measurement until then) and the plant applies the command of period k - d_c
(its initial rotor speeds until then); the trace records the applied command; with `delay.compensate`
the controller predicts the state over both delays (`quadfail_controller/delay_compensation.py`). The
plant may differ from the controller's model (`plant:`), and per run (`uncertainty:`): each run then
flies its own plant, the same one it flies alone.
"""

from __future__ import annotations

import sys
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass

import numpy as np
from tqdm import tqdm

from quadfail_controller.base import Controller, Observation
from quadfail_controller.delay_compensation import compensated
from quadfail_controller.landing import Landing
from quadfail_controller.registry import make_controller
from quadfail_core.errors import UserError
from quadfail_core.scenario import Scenario, controller_vehicle, plant_vehicle, plant_vehicles
from quadfail_core.state import N_ROTORS
from quadfail_core.vehicle import Vehicle
from quadfail_core.wire import observation_from_state, wire_time
from quadfail_eval.metrics import MetricsAccumulator, RunMetrics
from quadfail_sim.delay import DelayLine
from quadfail_sim.noise import SensorNoise
from quadfail_sim.simulator import BatchSimulator
from quadfail_sim.wind import scenario_wind

TRACE_POINTS = 20000  # samples per traced run, at least; longer runs are decimated


@dataclass
class Trace:
    """Time histories of a few runs, for plots: time (T,), state (T, runs, 12), rotor speed, command."""

    run_index: np.ndarray
    time_s: np.ndarray
    state: np.ndarray
    rotor_speed: np.ndarray
    rotor_speed_cmd: np.ndarray


@dataclass
class EvalResult:
    scenario: Scenario
    vehicle: Vehicle
    controller: str
    runs: list[RunMetrics]
    trace: Trace


@dataclass
class Period:
    """What one control period of run 0..N-1 saw and did, handed to an `observer` (resim records it)."""

    index: int
    time_s: float
    measured_state: np.ndarray  # (N, 12) as the controller sees it (noise, delay), before the quaternion trip
    health: np.ndarray  # (4,)
    rotor_speed: np.ndarray  # (N, 4) actual, at the start of the period
    rotor_speed_cmd: np.ndarray  # (N, 4) as the controller sent it (the plant applies it d_c periods later)
    controller: str


def run_scenario(scenario: Scenario, controller: Controller | str | None = None, trace_runs: int = 4,
                 progress: bool | None = None, health_of_period=None, switch_at_period=None,
                 observer=None, max_periods: int | None = None, first_run: int = 0) -> EvalResult:
    """Fly all runs of `scenario`; the controller defaults to the scenario's.

    For re-simulation: `health_of_period(k)` overrides the fault schedule's health (4,) of period k,
    `switch_at_period(k)` may return a controller name to switch to from period k on, `observer(Period)`
    sees every period, `max_periods` ends the run early, and `first_run` numbers the runs from there
    (their random draws and noise, and `RunMetrics.run`), so one recorded run k can be flown again alone,
    and runs [a, b) of a campaign are `first_run=a` with `runs = b - a`: the same metrics as in one batch.
    """
    vehicle, model = plant_vehicle(scenario), controller_vehicle(scenario)
    plants = plant_vehicles(scenario, first_run)
    if controller is None or isinstance(controller, str):
        controller = make_controller(controller or scenario.controller, model, scenario.target)
    controller = compensated(controller, scenario.delay)
    n, period, steps = scenario.runs, scenario.control_period_s, scenario.control_steps
    detector = make_detector(scenario, model, n)
    landing = None
    wind = scenario_wind(scenario.wind, scenario.target.altitude_m, scenario.sim_step_s, scenario.seed, n, first_run)
    sim = BatchSimulator(plants, n, step_s=scenario.sim_step_s, wind=wind)
    rotor_speed = (None if scenario.initial_rotor_speed_radps is None
                   else np.tile(scenario.initial_rotor_speed_radps, (n, 1)))
    sim.reset(np.stack([scenario.initial_state_of(first_run + i) for i in range(n)]), rotor_speed)
    controller.reset(n)
    noise = SensorNoise(scenario.sensor_noise_std, scenario.seed, n, first_run=first_run)
    state_delay = DelayLine(scenario.delay.state_periods)
    command_delay = DelayLine(scenario.delay.command_periods, first=sim.rotor_speed.copy())
    schedule = scenario.schedule
    metrics = MetricsAccumulator(scenario, sim.state, first_run)

    traced = np.arange(min(trace_runs, n))
    every = 1  # doubles whenever the trace grows past 2 * TRACE_POINTS samples
    samples: dict[str, list] = {"time_s": [], "state": [], "rotor_speed": [], "rotor_speed_cmd": []}

    def sample(time_s, cmd):
        samples["time_s"].append(time_s)
        samples["state"].append(sim.state[traced].copy())
        samples["rotor_speed"].append(sim.rotor_speed[traced].copy())
        samples["rotor_speed_cmd"].append(cmd[traced].copy())

    cmd = np.zeros((n, N_ROTORS))
    applied = cmd
    bar = tqdm(total=steps, desc=f"{scenario.name} x{n}", unit="step", leave=False,
               disable=(not progress) if progress is not None else (n * steps < 200_000 or not sys.stderr.isatty()))
    for k in range(steps if max_periods is None else min(steps, max_periods)):
        time_s = k * period
        health = schedule.health_at(time_s) if health_of_period is None else health_of_period(k)
        switch = switch_at_period(k) if switch_at_period is not None else None
        if switch is not None and switch != controller.name:
            controller = compensated(make_controller(switch, model, scenario.target), scenario.delay)
            controller.reset(n)
        sim.set_effectiveness(np.tile(health, (n, 1)))
        measured = state_delay.push(noise.apply(sim.state))  # drawn at its own period, seen d_s later
        obs = Observation(time_s=wire_time(time_s), state=observation_from_state(measured))
        if detector is not None:
            detector.update(obs.time_s, obs.state, cmd if k > 0 else None)
            obs.rotor_health = detector.health_estimate.copy()
        elif scenario.controller_knows_fault:
            obs.rotor_health = np.tile(health, (n, 1))
        if scenario.landing_at_s is not None and time_s >= scenario.landing_at_s - 1e-9:
            landing = landing or Landing(scenario.target, time_s)
            controller.set_target(landing.target_at(time_s))
        cmd = controller.act(obs, period)
        applied = command_delay.push(cmd)
        if observer is not None:
            observer(Period(k, time_s, measured, health, sim.rotor_speed.copy(), cmd, controller.name))
        if k % every == 0:
            sample(time_s, applied)
            if len(samples["time_s"]) > 2 * TRACE_POINTS:
                for key in samples:
                    samples[key] = samples[key][::2]
                every *= 2
        sim.step(applied, period)
        metrics.update(sim.time_s, sim.state, sim.termination)
        bar.update(1)
        if not sim.active.any():
            break
    bar.close()
    sample(sim.time_s, applied)
    trace = Trace(traced, *(np.asarray(samples[key]) for key in ("time_s", "state", "rotor_speed", "rotor_speed_cmd")))
    detections = (detector.detected_rotor, detector.detection_time_s) if detector is not None else (None, None)
    return EvalResult(scenario, vehicle, controller.name, metrics.finish(sim, *detections), trace)


Flight = tuple["EvalResult | UserError", float]  # a job's result (or the controller's refusal) and its seconds


def flights(jobs: Sequence[tuple[Scenario, str | None, int]], cluster=None,
            desc: str = "") -> Callable[[int], Flight]:
    """For (scenario, controller, trace_runs) jobs: a function from job i to its `Flight`. Without `cluster`
    job i is flown when it is asked for (its seconds: wall), so a caller that stops early flies no more;
    with one (a `quadfail_eval.cluster.Cluster`) every job's batches are flown at once first (its seconds:
    the busy time of its batches)."""
    if cluster is not None:
        from quadfail_eval.cluster import fly_scenarios

        flown = fly_scenarios(cluster, jobs, desc=desc)
        return flown.__getitem__

    def fly(i: int) -> Flight:
        scenario, controller, trace_runs = jobs[i]
        start = time.perf_counter()
        try:
            result: EvalResult | UserError = run_scenario(scenario, controller, trace_runs=trace_runs)
        except UserError as exc:
            result = exc
        return result, time.perf_counter() - start

    return fly


def make_detector(scenario: Scenario, model: Vehicle, n: int):
    """The scenario's fault detector (on the controller's model of the vehicle), or None."""
    if not scenario.detector:
        return None
    from quadfail_fault.detector import FaultDetector

    return FaultDetector(model, n, scenario.control_period_s)
