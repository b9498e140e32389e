"""Emergency landing: after a rotor loss a quadrotor can only land or terminate (as PX4 does).

A landing moves the controller's target, nothing else: from its start the target keeps x, y and
heading and its altitude ramps down from the target in force, at `descent_rate_mps` down to
`flare_altitude_m`, then at the slower `final_rate_mps`, until it rests at `floor_altitude_m`, below
the ground (altitude 0), so that a vehicle that lags its target still touches down rather than
hovering just above the ground. The caller hands `target_at(t)` to `Controller.set_target` each
control period before `act`; the controller's own law does the rest. One landing serves a batch:
its vehicles start from near the same hover.
"""

from __future__ import annotations

from dataclasses import dataclass

from quadfail_core.target import Target


@dataclass(frozen=True)
class LandingProfile:
    """How fast the target comes down [m/s], where it slows [m] and where it stops [m, altitude]."""

    descent_rate_mps: float = 1.0
    flare_altitude_m: float = 5.0  # below this target altitude the target descends at final_rate_mps
    final_rate_mps: float = 0.5  # the touchdown speed: every controller here lands at its target's rate
    floor_altitude_m: float = -2.0  # the target never goes lower: below the ground, past any tracking lag

    def __post_init__(self):
        if not (self.descent_rate_mps > 0 and self.final_rate_mps > 0):
            raise ValueError(f"descent rates must be positive, got {self.descent_rate_mps}, {self.final_rate_mps}")
        if not self.floor_altitude_m < min(self.flare_altitude_m, 0.0):
            raise ValueError(f"the floor ({self.floor_altitude_m} m) must lie below the ground (0 m) and the flare "
                             f"altitude ({self.flare_altitude_m} m)")

    def altitude_at(self, start_altitude_m: float, elapsed_s: float) -> float:
        """Target altitude [m] elapsed_s after a landing from start_altitude_m began."""
        elapsed = max(elapsed_s, 0.0)
        if start_altitude_m <= self.floor_altitude_m:
            return start_altitude_m  # already at or below the floor: never climb
        flare = min(start_altitude_m, self.flare_altitude_m)
        to_flare_s = (start_altitude_m - flare) / self.descent_rate_mps
        if elapsed <= to_flare_s:
            return start_altitude_m - self.descent_rate_mps * elapsed
        return max(flare - self.final_rate_mps * (elapsed - to_flare_s), self.floor_altitude_m)

    def duration_s(self, start_altitude_m: float) -> float:
        """Time [s] until the target reaches the ground (altitude 0) from start_altitude_m."""
        if start_altitude_m <= 0.0:
            return 0.0
        flare = min(start_altitude_m, max(self.flare_altitude_m, 0.0))
        return (start_altitude_m - flare) / self.descent_rate_mps + flare / self.final_rate_mps


class Landing:
    """The moving target of one landing that began at start_time_s with `target` in force."""

    def __init__(self, target: Target, start_time_s: float, profile: LandingProfile = LandingProfile()):
        self.start = target
        self.start_time_s = float(start_time_s)
        self.profile = profile

    def target_at(self, time_s: float) -> Target:
        """The target at time_s: the starting one at a lower altitude (the start's before start_time_s)."""
        start = self.start
        return Target(self.profile.altitude_at(start.altitude_m, time_s - self.start_time_s),
                      start.x_m, start.y_m, start.yaw_rad)
