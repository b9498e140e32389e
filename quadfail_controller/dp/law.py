"""The packed parameter vector of the compiled DP law (`kernels.dp_law`), shared by the build and the controller."""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from quadfail_controller.dp import kernels
from quadfail_controller.position_hold import NO_HOLD, PositionHold
from quadfail_controller.symmetry import RotorFrame
from quadfail_core.vehicle import Vehicle


@dataclass(frozen=True)
class CollectiveTrim:
    """The integral trim b of the DP collective: the law asks m (g + a_table + b) / cos(tilt),
    b' = -gain (altitude - target), |b| <= max (`kernels.dp_law`; why: docs/controllers.md, "Position
    hold in wind"). The law turns thrust into rotor speed with the static k Omega^2; eq. 5 gives less
    where the air goes through the disc from above (a tilt into the wind, a downdraft), and the
    altitude table tops out at +5 m/s^2, so without b such a deficit leaves the vehicle sinking.
    gain 2 1/s^3: a 1 m error adds 2 m/s^2 per second, slower than the table's own altitude response
    (it answers a 1 m error with its full 5 m/s^2 at once); max 0.5 g, more than the rotors can add."""

    gain_per_s3: float = 2.0
    max_mps2: float = 4.9

    def __post_init__(self):
        for name in ("gain_per_s3", "max_mps2"):
            value = getattr(self, name)
            if not (isinstance(value, (int, float)) and math.isfinite(value) and value >= 0.0):
                raise ValueError(f"CollectiveTrim.{name} must be a finite number >= 0, got {value!r}")


DEFAULT_TRIM = CollectiveTrim()
NO_TRIM = CollectiveTrim(gain_per_s3=0.0)  # the table's acceleration alone


def law_params(vehicle: Vehicle, target_altitude_m: float = 0.0, frames: dict[int, RotorFrame] | None = None,
               min_vertical: float = 0.5, target_xy_m: tuple[float, float] = (0.0, 0.0),
               hold: PositionHold = NO_HOLD, trim: CollectiveTrim = NO_TRIM) -> np.ndarray:
    """The packed parameter vector of `kernels.dp_law` (frames: physical failed rotor -> frame; hold: the
    position loop, trim: the collective's integral trim, both off by default: the build never uses them)."""
    p = np.zeros(kernels.N_LAW)
    p[kernels.MASS], p[kernels.GRAVITY] = vehicle.mass_kg, vehicle.gravity_mps2
    p[kernels.THRUST_CONST], p[kernels.THRUST_MAX] = vehicle.thrust_constant, vehicle.max_rotor_thrust_n
    p[kernels.SPEED_MIN], p[kernels.SPEED_MAX] = vehicle.rotor_speed_min_radps, vehicle.rotor_speed_max_radps
    p[kernels.MIN_VERTICAL], p[kernels.TARGET_ALTITUDE] = min_vertical, target_altitude_m
    p[kernels.TARGET_X], p[kernels.TARGET_Y] = target_xy_m
    p[kernels.HOLD_KP], p[kernels.HOLD_KD], p[kernels.HOLD_KI] = hold.kp, hold.kd, hold.ki
    p[kernels.HOLD_MAX_ACCEL] = hold.max_accel_mps2(vehicle.gravity_mps2)
    p[kernels.HOLD_PD_MAX_ACCEL] = hold.max_pd_accel_mps2(vehicle.gravity_mps2)
    p[kernels.ALT_KI], p[kernels.ALT_I_MAX] = trim.gain_per_s3, trim.max_mps2
    for rotor, frame in (frames or {}).items():
        f = kernels.FRAMES + (rotor - 1) * kernels.FRAME_SIZE
        p[f], p[f + 1] = 1.0, frame.det
        p[f + 2:f + 11] = frame.matrix.ravel()
        p[f + 11:f + 15] = frame.roles
    return p
