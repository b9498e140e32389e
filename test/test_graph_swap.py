"""Controller swaps in real time never drop a period: `quadfail fly --realtime`, swapped through the
controller node's parameter service between every ordered pair of dp, ddpg, relaxed-hover and baseline,
at 100 Hz and 500 Hz, against the same flight without swaps."""

from __future__ import annotations

import json
import threading
from pathlib import Path

import numpy as np
import pytest
from graph_helpers import Monitor

from quadfail_ros.bringup import FlightResult, fly

START_S = 2.0  # sim seconds before the first swap
STINT_S = 0.5  # sim seconds each controller flies
# From dp, every ordered pair of the four once (an Euler circuit of the complete directed graph).
EVERY_PAIR = ["ddpg", "relaxed-hover", "baseline", "dp", "relaxed-hover", "dp", "baseline", "ddpg", "baseline",
              "relaxed-hover", "ddpg", "dp"]
# A loaded 2-core machine drops real-time periods in any flight, and how many varies from run to run (at
# 500 Hz under load, from a few to half of them); swaps may not add more than this beyond the flight
# without swaps. A swap that built its controller in the loop would cost 0.2-1.5 s of periods at once.
LATE_SLACK = 0.005  # of the periods
LATE_NOISE = 1.0  # of the late periods of the flight without swaps


def _scenario(path: Path, rate_hz: int, duration_s: float) -> Path:
    path.write_text(f"name: swap_{rate_hz}\nvehicle: hummingbird\ncontroller: dp\nduration_s: {duration_s}\n"
                    f"control_rate_hz: {rate_hz}\ninitial_state: {{Zn: -100.0}}\n")
    return path


def _fly(scenario: Path, run_dir: Path, swaps: list[str]) -> tuple[FlightResult, dict, list[str], list[str]]:
    """Fly in real time, asking for each swap STINT_S after the last; (flight, plant counts, refusals, switches)."""
    out: dict = {}
    flight = threading.Thread(target=lambda: out.update(result=fly(
        str(scenario), realtime=True, run_dir=run_dir, record=False, echo=lambda *_: None,
        extra={"sim": {"wait_for_subscribers": 2}})))  # the controller and this monitor: none starts late
    mon = Monitor(record_commands=False)
    refused: list[str] = []
    flight.start()
    try:
        mon.wait_sim_time(START_S, 120)
        for k, name in enumerate(swaps):
            (result,) = mon.set_params("controller", [("controller", name)])
            if not result.successful:
                refused.append(f"{name}: {result.reason}")
            mon.wait_sim_time(START_S + (k + 1) * STINT_S, 60)
    finally:
        flight.join(300)
        mon.close()
    assert "result" in out, "the flight did not end"
    result = out["result"]
    counts = json.loads(str(np.load(result.trajectory)["counts"])) if result.trajectory.exists() else {}
    # the controller's own log (it also goes out on /diagnostics, which a monitor may join late)
    switches = [line for line in (run_dir / "controller.log").read_text().splitlines() if "switched controller" in line]
    return result, counts, refused, switches


@pytest.mark.parametrize("rate_hz", [100, 500])
def test_realtime_swaps_between_every_pair_drop_no_period(tmp_path, rate_hz):
    duration = START_S + STINT_S * (len(EVERY_PAIR) + 1)
    scenario = _scenario(tmp_path / "swap.yaml", rate_hz, duration)
    periods = round(duration * rate_hz)

    still, still_counts, _, _ = _fly(scenario, tmp_path / "still", [])
    assert still.ok, still.problems

    swapped, counts, refused, switches = _fly(scenario, tmp_path / "swapped", EVERY_PAIR)
    assert swapped.ok, swapped.problems
    flown = [name for name in EVERY_PAIR if not any(r.startswith(name + ":") for r in refused)]
    if rate_hz == 100:
        assert refused == []
    else:  # the DDPG policy was trained at 100 Hz: it is refused with the reason, and the flight goes on
        assert refused and all(r.startswith("ddpg:") and "control period" in r for r in refused), refused
    expected, active = [], "dp"
    for name in flown:
        if name != active:
            expected.append(f"{active} -> {name}")
            active = name
    got = [m.split("switched controller ")[1].split(" at ")[0] for m in switches]
    assert got == expected, (refused, switches)
    print(f"\n{rate_hz} Hz, {periods} periods: late commands {still_counts['late_commands']} without swaps, "
          f"{counts['late_commands']} with {len(expected)} swaps; failsafe entries {counts['failsafe_entries']}")
    assert counts["failsafe_entries"] == 0, counts
    allowed = still_counts["late_commands"] * (1.0 + LATE_NOISE) + LATE_SLACK * periods
    assert counts["late_commands"] <= allowed, (counts, still_counts)

