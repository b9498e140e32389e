#!/usr/bin/env python3
"""Controller cost: wall time of one control step (`Controller.act`) for a single vehicle, on one core.

For each controller (default: baseline, dp, dp-paper) the bench draws states the way the randomised
scenario does (random_1000: Table 3 disturbances, every heading) with a random lost rotor each, and
times `act(Observation(t, state (1, 12), health (1, 4)), 0.01)` one call at a time (perf_counter_ns),
after a warm-up that compiles everything. It reports p50, p99 and the mean in microseconds; for `dp`
also the compiled law alone (`kernels.dp_batch` on the same state), i.e. what the Python `act` wrapper
adds. The process is pinned to one CPU and numba to one thread.

    .venv/bin/python bench/controllers.py [--json FILE] [--calls 20000] [--controllers baseline dp dp-paper]
    .venv/bin/python bench/controllers.py --controllers ddpg --batch   # DDPG: single state, kernel alone, batched
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import sys
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent.parent))

os.environ.setdefault("NUMBA_NUM_THREADS", "1")
if hasattr(os, "sched_setaffinity"):
    os.sched_setaffinity(0, {sorted(os.sched_getaffinity(0))[0]})

import numpy as np

from quadfail_controller.base import Observation
from quadfail_controller.registry import make_controller
from quadfail_core.scenario import load_scenario, plant_vehicle
from quadfail_core.wire import observation_from_state

DEFAULT_CALLS = {"baseline": 20000, "dp": 20000, "dp-paper": 300, "ddpg": 20000}


def inputs(count: int, seed: int = 7):
    sc = load_scenario("random_1000").with_overrides(runs=count)
    states = observation_from_state(sc.initial_states())
    rng = np.random.default_rng(seed)
    health = np.ones((count, 4))
    health[np.arange(count), rng.integers(0, 4, count)] = 0.0
    return sc, states, health


def percentiles(ns: np.ndarray) -> dict:
    us = ns / 1e3
    return {"p50_us": float(np.percentile(us, 50)), "p99_us": float(np.percentile(us, 99)),
            "mean_us": float(us.mean()), "max_us": float(us.max()), "calls": len(us)}


def time_controller(name: str, calls: int) -> dict:
    sc, states, health = inputs(1000)
    vehicle = plant_vehicle(sc)
    ctrl = make_controller(name, vehicle, sc.target)
    ctrl.reset(1)
    for k in range(min(calls, 50)):  # warm-up: compile, fill caches
        ctrl.act(Observation(0.01 * k, states[k % 1000:k % 1000 + 1], health[k % 1000:k % 1000 + 1]), 0.01)
    obs = [Observation(0.01 * k, states[k:k + 1], health[k:k + 1]) for k in range(1000)]
    times = np.empty(calls, dtype=np.int64)
    clock = time.perf_counter_ns
    for k in range(calls):
        o = obs[k % 1000]
        t0 = clock()
        ctrl.act(o, 0.01)
        times[k] = clock() - t0
    result = {"controller": name, **percentiles(times)}
    if name == "dp":
        from quadfail_controller.dp import kernels
        from quadfail_controller.dp.policy import DPController
        from quadfail_controller.fault_tolerant import lost_rotors

        assert isinstance(ctrl, DPController)
        out, work, memory = np.empty((1, 4)), np.empty(24), np.zeros((1, kernels.N_MEMORY))
        lost = lost_rotors(health)  # read from the health before the clock starts: the law alone is timed
        law = np.empty(calls, dtype=np.int64)
        for k in range(calls):
            s, f = states[k % 1000:k % 1000 + 1], lost[k % 1000:k % 1000 + 1]
            t0 = clock()
            kernels.dp_batch(s, f, ctrl.params, *ctrl.att, *ctrl.alt, out, work, memory, 0.01)
            law[k] = clock() - t0
        result["compiled_law"] = percentiles(law)
    if name == "ddpg":
        result["compiled_law"] = ddpg_compiled_law(ctrl, states, health, calls)
    return result


# --- DDPG: the compiled policy alone, and batched throughput ------------------------------------

def ddpg_compiled_law(ctrl, states, health, calls: int) -> dict:
    """The DDPG kernel alone (features, symmetry frame, MLP, mixing) on one state, without `act`'s wrapper."""
    from quadfail_controller.ddpg import kernels
    from quadfail_controller.fault_tolerant import lost_rotors

    out = np.empty((1, 4))
    lost = lost_rotors(health)  # read from the health before the clock starts: the policy alone is timed
    law = np.empty(calls, dtype=np.int64)
    clock = time.perf_counter_ns
    for k in range(calls):
        s, f = states[k % 1000:k % 1000 + 1], lost[k % 1000:k % 1000 + 1]
        t0 = clock()
        kernels.policy_batch(s, f, ctrl._target_alt, ctrl._sdiag, ctrl._dets, ctrl._perms, ctrl._offset,
                             ctrl._scale, ctrl._clip, ctrl.policy.flat, ctrl.policy.sizes, ctrl._lo, ctrl._hi, ctrl._lo,
                             out)
        law[k] = clock() - t0
    return percentiles(law)


def batched_throughput(name: str, sizes=(1, 64, 256, 1000), seconds: float = 1.0) -> list[dict]:
    """`act` on N vehicles at once (as `quadfail eval` calls it): time per call and vehicle-steps per second."""
    sc, states, health = inputs(max(sizes))
    vehicle = plant_vehicle(sc)
    rows = []
    for n in sizes:
        ctrl = make_controller(name, vehicle, sc.target)
        ctrl.reset(n)
        obs = Observation(0.0, np.ascontiguousarray(states[:n]), np.ascontiguousarray(health[:n]))
        for _ in range(5):
            ctrl.act(obs, 0.01)
        calls, t0 = 0, time.perf_counter()
        while time.perf_counter() - t0 < seconds:
            ctrl.act(obs, 0.01)
            calls += 1
        per_call = (time.perf_counter() - t0) / calls
        rows.append({"controller": name, "vehicles": n, "us_per_call": per_call * 1e6,
                     "us_per_vehicle": per_call * 1e6 / n, "vehicle_steps_per_s": n / per_call})
    return rows


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--controllers", nargs="+", default=["baseline", "dp", "dp-paper"])
    parser.add_argument("--calls", type=int, help="calls per controller (default: 20000; dp-paper 300)")
    parser.add_argument("--json", help="write the results here")
    parser.add_argument("--batch", nargs="*", type=int, metavar="N",
                        help="also time ddpg's act on N vehicles at once (default sizes 1 64 256 1000)")
    args = parser.parse_args(argv)
    import numba

    numba.set_num_threads(1)
    results = []
    for name in args.controllers:
        r = time_controller(name, args.calls or DEFAULT_CALLS.get(name, 2000))
        results.append(r)
        line = f"{name:10s} p50 {r['p50_us']:10.1f} us   p99 {r['p99_us']:10.1f} us   mean {r['mean_us']:10.1f} us"
        if "compiled_law" in r:
            c = r["compiled_law"]
            line += f"   (compiled law alone: p50 {c['p50_us']:.1f} us, p99 {c['p99_us']:.1f} us)"
        print(line + f"   [{r['calls']} calls]", flush=True)
    if args.batch is not None:
        for row in batched_throughput("ddpg", tuple(args.batch) or (1, 64, 256, 1000)):
            results.append(row)
            print(f"ddpg x{row['vehicles']:<5d} {row['us_per_call']:10.1f} us per call, "
                  f"{row['us_per_vehicle']:6.2f} us per "
                  f"vehicle, {row['vehicle_steps_per_s']:12,.0f} vehicle-steps/s", flush=True)
    if args.json:
        doc = {"machine": platform.machine(), "processor": platform.processor(), "python": platform.python_version(),
               "cpus_available": len(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else None,
               "numba_threads": numba.get_num_threads(), "results": results}
        Path(args.json).write_text(json.dumps(doc, indent=2) + "\n")
    return 0


if __name__ == "__main__":
    sys.exit(main())
