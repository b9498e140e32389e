"""The packed parameter vector of the compiled DP law (`kernels.dp_law`), shared by the build and the controller."""

from __future__ import annotations

import numpy as np

from quadfail_controller.dp import kernels
from quadfail_controller.position_hold import NO_HOLD, PositionHold
from quadfail_controller.symmetry import RotorFrame
from quadfail_core.vehicle import Vehicle


def law_params(vehicle: Vehicle, target_altitude_m: float = 0.0, frames: dict[int, RotorFrame] | None = None,
               min_vertical: float = 0.5, target_xy_m: tuple[float, float] = (0.0, 0.0),
               hold: PositionHold = NO_HOLD) -> np.ndarray:
    """The packed parameter vector of `kernels.dp_law` (frames: physical failed rotor -> frame; hold: the
    position loop, off by default: the build never uses it)."""
    p = np.zeros(kernels.N_LAW)
    p[kernels.MASS], p[kernels.GRAVITY] = vehicle.mass_kg, vehicle.gravity_mps2
    p[kernels.THRUST_CONST], p[kernels.THRUST_MAX] = vehicle.thrust_constant, vehicle.max_rotor_thrust_n
    p[kernels.SPEED_MIN], p[kernels.SPEED_MAX] = vehicle.rotor_speed_min_radps, vehicle.rotor_speed_max_radps
    p[kernels.MIN_VERTICAL], p[kernels.TARGET_ALTITUDE] = min_vertical, target_altitude_m
    p[kernels.TARGET_X], p[kernels.TARGET_Y] = target_xy_m
    p[kernels.HOLD_KP], p[kernels.HOLD_KD] = hold.kp, hold.kd
    p[kernels.HOLD_MAX_ACCEL] = hold.max_accel_mps2(vehicle.gravity_mps2)
    for rotor, frame in (frames or {}).items():
        f = kernels.FRAMES + (rotor - 1) * kernels.FRAME_SIZE
        p[f], p[f + 1] = 1.0, frame.det
        p[f + 2:f + 11] = frame.matrix.ravel()
        p[f + 11:f + 15] = frame.roles
    return p
