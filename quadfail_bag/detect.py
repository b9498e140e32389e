"""`quadfail bag detect BAG`: run the fault detector over a recorded flight, after the fact.

The detector sees what it would have seen live: each recorded state (the measured one, decoded from
Odometry) with the command that answered the state before it. The recorded rotor health, which the
detector never sees, gives the truth it is scored against.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np

from quadfail_bag.flight_record import load_flight_record
from quadfail_core.scenario import controller_vehicle, scenario_from_dict


@dataclass(frozen=True)
class RecordedDetection:
    bag: Path
    fault_time_s: float | None  # first period whose recorded health shows a rotor below 1
    fault_rotor: int | None
    fault_effectiveness: float | None
    detected_rotor: int | None
    detection_time_s: float | None
    effectiveness_estimate: float | None

    @property
    def delay_s(self) -> float | None:
        if self.detection_time_s is None or self.fault_time_s is None:
            return None
        return self.detection_time_s - self.fault_time_s

    def describe(self) -> str:
        truth = ("no fault recorded" if self.fault_rotor is None else
                 f"recorded: rotor {self.fault_rotor} at {self.fault_effectiveness:.0%} from {self.fault_time_s:.3f} s")
        if self.detected_rotor is None:
            return f"{truth}; detector: nothing detected"
        delay = f" ({self.delay_s * 1000:+.0f} ms)" if self.delay_s is not None else ""
        return (f"{truth}; detector: rotor {self.detected_rotor} at {self.effectiveness_estimate:.0%} "
                f"at {self.detection_time_s:.3f} s{delay}")


def detect_recorded(bag: Path) -> RecordedDetection:
    from quadfail_fault.detector import FaultDetector

    record = load_flight_record(Path(bag))
    scenario = scenario_from_dict(record.scenario_dict(), f"{bag} (recorded scenario)")
    detector = FaultDetector(controller_vehicle(scenario), 1, scenario.control_period_s)
    steps = min(len(record.state), len(record.command))
    for k in range(steps):
        detector.update(float(record.state_time_s[k]), record.state[k][None],
                        record.command[k - 1][None] if k > 0 else None)
    faulty = [j for j, h in enumerate(record.health) if (h < 1.0).any()]
    fault_rotor = fault_time = fault_eff = None
    if faulty:
        j = faulty[0]
        fault_rotor = int(np.argmin(record.health[j])) + 1
        fault_time, fault_eff = j * scenario.control_period_s, float(record.health[j].min())
    rotor = int(detector.detected_rotor[0])
    return RecordedDetection(
        bag=Path(bag), fault_time_s=fault_time, fault_rotor=fault_rotor, fault_effectiveness=fault_eff,
        detected_rotor=rotor or None,
        detection_time_s=float(detector.detection_time_s[0]) if rotor else None,
        effectiveness_estimate=float(detector.effectiveness_estimate[0]) if rotor else None,
    )
