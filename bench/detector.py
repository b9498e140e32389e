#!/usr/bin/env python3
"""Rotor-fault detector: false alarms on healthy flights, detection delay and estimate error on faults.

Closed loop, batched: BatchSimulator (the true plant) + a controller + SensorNoise + the wire round trip
+ FaultDetector. Each period k: the detector sees the measured state and the command of period k-1,
then the controller acts on `Observation(rotor_health=detector.health_estimate)`.

Healthy: N runs (default 1000) of 60 s under the baseline, initial states randomised like random_1000
(Table 3 ranges, every heading), noise on; optionally with the plant's mass and inertia off by a
factor (the detector keeps the nominal vehicle). A false alarm is any detection.

Faults: a total loss (and partial losses 0.9, 0.7, 0.5, 0.3) of each rotor, in hover at 100 m, while
climbing (target 5 m above: 2.9 m/s; 20 m above: 7.8 m/s at full throttle) and while flying forward
(target 40 m ahead: 6 m/s) under the baseline, several noise seeds each (FAULT_CASES). After detection the
controller is `dp`, which flies the baseline until the detector reports a rotor below 0.5. Reported
per case: isolated right / wrong / missed, delay after the fault (median, max), and the effectiveness
estimate at detection and 1 s later (error = estimate - truth).

    .venv/bin/python bench/detector.py [--runs 1000] [--duration 60] [--seeds 8] [--json FILE]
        [--mismatch 1.1 0.9] [--noise-scale 1.0] [--skip-healthy] [--skip-faults] [--config FIELD=VALUE ...]
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import sys
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent.parent))

from quadfail_controller.base import Observation
from quadfail_controller.registry import make_controller
from quadfail_core.scenario import load_scenario
from quadfail_core.target import Target
from quadfail_core.vehicle import Vehicle, load_vehicle
from quadfail_core.wire import observation_from_state
from quadfail_fault.detector import DetectorConfig, FaultDetector
from quadfail_sim.noise import SensorNoise
from quadfail_sim.simulator import BatchSimulator

PERIOD_S = 0.01
HEALTHY_SCENARIO = "detection/healthy_noisy_1000.yaml"


def scenario_noise() -> np.ndarray:
    """(12,) sensor noise std of the shipped detection scenarios."""
    return load_scenario(HEALTHY_SCENARIO).sensor_noise_std


@dataclass
class Flight:
    detected_rotor: np.ndarray  # (n,)
    detection_time_s: np.ndarray  # (n,)
    effectiveness_at_detection: np.ndarray  # (n,)
    effectiveness_later: np.ndarray  # (n,) estimate refine_after_s after detection (nan if not reached)
    lost_time_s: np.ndarray  # (n,) when the plant ended the run (ground, tumble), nan if it did not


def fly(vehicle: Vehicle, states: np.ndarray, duration_s: float, noise_std: np.ndarray, seed: int,
        fault_rotor: np.ndarray | None = None, fault_time_s: float = np.inf,
        fault_effectiveness: np.ndarray | None = None,
        target: Target = Target(), controller: str = "baseline", plant_vehicle: Vehicle | None = None,
        config: DetectorConfig = DetectorConfig(), refine_after_s: float = 1.0) -> Flight:
    """Fly len(states) runs in closed loop with the detector in it; run j loses rotor fault_rotor[j]
    (1..4, 0 none) down to fault_effectiveness[j] at fault_time_s."""
    n = len(states)
    sim = BatchSimulator(plant_vehicle or vehicle, n)
    sim.reset(states)
    ctrl = make_controller(controller, vehicle, target)
    ctrl.reset(n)
    detector = FaultDetector(vehicle, n, PERIOD_S, config)
    noise = SensorNoise(noise_std, seed, n)
    faulty = np.ones((n, 4))
    if fault_rotor is not None:
        assert fault_effectiveness is not None, "fault_rotor needs fault_effectiveness"
        rows = np.flatnonzero(fault_rotor > 0)
        faulty[rows, fault_rotor[rows] - 1] = fault_effectiveness[rows]
    at_detection = np.full(n, np.nan)
    later = np.full(n, np.nan)
    lost_time = np.full(n, np.nan)
    cmd = None
    for k in range(round(duration_s / PERIOD_S)):
        time_s = k * PERIOD_S
        if abs(time_s - fault_time_s) < 0.5 * PERIOD_S:
            sim.set_effectiveness(faulty)
        measured = observation_from_state(noise.apply(sim.state))
        detector.update(time_s, measured, cmd)
        new = np.isnan(at_detection) & (detector.detected_rotor > 0)
        at_detection[new] = detector.effectiveness_estimate[new]
        due = np.isnan(later) & (np.abs(time_s - detector.detection_time_s - refine_after_s) < 0.5 * PERIOD_S)
        later[due] = detector.effectiveness_estimate[due]
        cmd = ctrl.act(Observation(time_s, measured, detector.health_estimate), PERIOD_S)
        sim.step(cmd, PERIOD_S)
        lost_time[np.isnan(lost_time) & ~sim.active] = sim.time_s
    return Flight(detector.detected_rotor.copy(), detector.detection_time_s.copy(), at_detection, later, lost_time)


def scaled_plant(vehicle: Vehicle, scale: float | None) -> Vehicle | None:
    """The vehicle with mass and inertia times scale (the detector and controller keep the nominal one)."""
    if scale is None:
        return None
    return dataclasses.replace(vehicle, mass_kg=vehicle.mass_kg * scale, inertia_xx=vehicle.inertia_xx * scale,
                               inertia_yy=vehicle.inertia_yy * scale, inertia_zz=vehicle.inertia_zz * scale)


def healthy(vehicle: Vehicle, runs: int, duration_s: float, noise_std: np.ndarray, mismatch: float | None,
            config: DetectorConfig) -> dict:
    sc = load_scenario(HEALTHY_SCENARIO).with_overrides(runs=runs)
    plant = scaled_plant(vehicle, mismatch)
    t0 = time.perf_counter()
    flight = fly(vehicle, sc.initial_states(), duration_s, noise_std, sc.seed, target=sc.target, plant_vehicle=plant,
                 config=config)
    wall = time.perf_counter() - t0
    # A vehicle the baseline lost (tumbled, or on the ground) is frozen by the plant; a detection on its
    # frozen state afterwards is no false alarm of a flying vehicle, and is counted apart.
    detected = flight.detected_rotor > 0
    after_loss = detected & (flight.detection_time_s >= flight.lost_time_s)
    alarms = np.flatnonzero(detected & ~after_loss)
    return {"case": "healthy" + (f" mass,inertia x{mismatch}" if mismatch is not None else ""), "runs": runs,
            "duration_s": duration_s, "false_alarms": len(alarms),
            "lost": int(np.isfinite(flight.lost_time_s).sum()), "detections_after_loss": int(after_loss.sum()),
            "alarm_runs": alarms[:20].tolist(), "alarm_times_s": flight.detection_time_s[alarms][:20].tolist(),
            "wall_s": wall}


FAULT_CASES = {
    # name: (target, fault time); every run starts in hover at 100 m. What the baseline is doing then:
    "hover": (Target(altitude_m=100.0), 2.0),
    "climb": (Target(altitude_m=105.0), 0.75),  # climbing at 2.9 m/s
    "climb_full": (Target(altitude_m=120.0), 1.0),  # climbing at 7.8 m/s, every motor at its maximum speed
    "forward": (Target(altitude_m=100.0, x_m=40.0), 1.5),  # 6 m/s forward, pitched 0.48 rad, climbing 2.5 m/s
}


def faults(vehicle: Vehicle, seeds: int, noise_std: np.ndarray, effectiveness_levels, config: DetectorConfig,
           cases=tuple(FAULT_CASES), mismatch: float | None = None) -> list[dict]:
    """Every case x rotor x seed in one batch per (case, effectiveness); partial losses other than 50 %
    in hover only."""
    rows = []
    plant = scaled_plant(vehicle, mismatch)
    for case in cases:
        target, fault_time = FAULT_CASES[case]
        for eff in effectiveness_levels:
            if case != "hover" and eff not in (0.0, 0.5):
                continue
            rotor = np.repeat(np.arange(1, 5), seeds)
            n = len(rotor)
            states = np.zeros((n, 12))
            states[:, 11] = -100.0
            t0 = time.perf_counter()
            f = fly(vehicle, states, fault_time + 1.5, noise_std, seed=17, fault_rotor=rotor, fault_time_s=fault_time,
                    fault_effectiveness=np.full(n, eff), target=target, controller="dp", plant_vehicle=plant,
                    config=config)
            wall = time.perf_counter() - t0
            delay = f.detection_time_s - fault_time
            early = f.detected_rotor > 0
            early &= delay < 0  # detected before the fault: a false alarm
            right = (f.detected_rotor == rotor) & ~early
            wrong = (f.detected_rotor > 0) & (f.detected_rotor != rotor) & ~early
            d = delay[right]
            rows.append({
                "case": case + (f" x{mismatch}" if mismatch is not None else ""), "effectiveness": eff, "runs": n,
                "right": int(right.sum()), "wrong": int(wrong.sum()), "early": int(early.sum()),
                "missed": int((f.detected_rotor == 0).sum()),
                "within_0.2s": int((right & (delay <= 0.2 + 1e-9)).sum()),
                "delay_median_s": float(np.median(d)) if len(d) else None,
                "delay_max_s": float(d.max()) if len(d) else None,
                "per_rotor_delay_max_s": [float(delay[right & (rotor == r)].max())
                                          if (right & (rotor == r)).any() else None
                                          for r in range(1, 5)],
                "estimate_error_at_detection": _spread(f.effectiveness_at_detection[right] - eff),
                "estimate_error_1s_later": _spread(f.effectiveness_later[right] - eff),
                "wall_s": wall,
            })
    return rows


def _spread(x: np.ndarray) -> dict | None:
    x = x[np.isfinite(x)]
    if not len(x):
        return None
    return {"mean": float(x.mean()), "min": float(x.min()), "max": float(x.max())}


def _config_field(item: str) -> tuple[str, object]:
    name, _, text = item.partition("=")
    kind = {f.name: f.type for f in dataclasses.fields(DetectorConfig)}.get(name)
    if kind is None:
        raise SystemExit(f"--config: DetectorConfig has no field {name!r}")
    return name, int(text) if kind == "int" else text if kind == "str" else float(text)


def _fmt(x, spec=".3f"):
    return "-" if x is None else format(x, spec)


def _fmt_spread(e: dict | None) -> str:
    return "-" if e is None else "/".join(format(e[key], "+.3f") for key in ("mean", "min", "max"))


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--runs", type=int, default=1000, help="healthy runs (default 1000)")
    parser.add_argument("--duration", type=float, default=60.0, help="healthy run length [s] (default 60)")
    parser.add_argument("--seeds", type=int, default=8, help="noise seeds per rotor and fault case (default 8)")
    parser.add_argument("--mismatch", type=float, nargs="*", default=[1.1, 0.9],
                        help="also fly the healthy runs with plant mass and inertia times these (default 1.1 0.9)")
    parser.add_argument("--mismatch-runs", type=int, default=200, help="runs per mismatch case (default 200)")
    parser.add_argument("--noise-scale", type=float, default=1.0, help="multiply the scenario's sensor noise")
    parser.add_argument("--skip-healthy", action="store_true")
    parser.add_argument("--skip-faults", action="store_true")
    parser.add_argument("--config", nargs="*", default=[], metavar="FIELD=VALUE",
                        help="override DetectorConfig fields, e.g. min_deficit=0.2 persistence_periods=6")
    parser.add_argument("--json", help="write the results here")
    args = parser.parse_args(argv)

    vehicle = load_vehicle("hummingbird")
    overrides: dict[str, Any] = dict(_config_field(item) for item in args.config)
    config = DetectorConfig(**overrides)
    noise_std = scenario_noise() * args.noise_scale
    print(f"sensor noise std (U V W P Q R phi theta psi X Y Z): {np.round(noise_std, 4).tolist()}", flush=True)
    results = {"noise_std": noise_std.tolist(), "config": dataclasses.asdict(config), "healthy": [], "faults": []}
    start = time.perf_counter()
    if not args.skip_healthy:
        cases = [(args.runs, None)] + [(args.mismatch_runs, m) for m in args.mismatch]
        for runs, mismatch in cases:
            r = healthy(vehicle, runs, args.duration, noise_std, mismatch, config)
            results["healthy"].append(r)
            print(f"{r['case']:32s} {r['runs']:5d} runs x {r['duration_s']:.0f} s: false alarms {r['false_alarms']}"
                  f"  (baseline lost {r['lost']}, detections after that {r['detections_after_loss']};"
                  f" alarm runs {r['alarm_runs']} at {np.round(r['alarm_times_s'], 2).tolist()})"
                  f"  [{r['wall_s']:.0f} s]",
                  flush=True)
    if not args.skip_faults:
        print("case            eff   runs right wrong early missed <=0.2s  delay med/max [s]  per-rotor max [s]"
              "   estimate error at detection (mean/min/max), 1 s later", flush=True)
        rows = faults(vehicle, args.seeds, noise_std, (0.0, 0.3, 0.5, 0.7, 0.9), config)
        for m in args.mismatch:  # the same faults with the plant's mass and inertia off
            rows += faults(vehicle, args.seeds, noise_std, (0.0, 0.5), config, ("hover", "forward"), mismatch=m)
        for r in rows:
            results["faults"].append(r)
            per = " ".join(_fmt(x, ".2f") for x in r["per_rotor_delay_max_s"])
            print(f"{r['case']:15s} {r['effectiveness']:.1f} {r['runs']:6d} {r['right']:5d} {r['wrong']:5d}"
                  f" {r['early']:5d} {r['missed']:6d} {r['within_0.2s']:6d}   {_fmt(r['delay_median_s'])}/"
                  f"{_fmt(r['delay_max_s'])}        {per:19s}  {_fmt_spread(r['estimate_error_at_detection']):22s}"
                  f"  {_fmt_spread(r['estimate_error_1s_later'])}", flush=True)
    results["wall_s"] = time.perf_counter() - start
    print(f"wall time {results['wall_s']:.0f} s", flush=True)
    if args.json:
        Path(args.json).write_text(json.dumps(results, indent=2) + "\n")
    return 0


if __name__ == "__main__":
    sys.exit(main())
