"""Where the vehicle should be: scenarios set it, controllers fly to it, a landing moves it."""

from __future__ import annotations

from dataclasses import dataclass


@dataclass(frozen=True)
class Target:
    """NED position (altitude = -Zn) and heading."""

    altitude_m: float = 100.0
    x_m: float = 0.0
    y_m: float = 0.0
    yaw_rad: float = 0.0
