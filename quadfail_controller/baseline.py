"""The nominal baseline: a cascaded position / attitude controller for four healthy rotors.

Outer loop: PID on NED position gives a desired force f = m (a_des - g e3). Inner loop: the
geometric attitude controller of Lee, Leok and McClamroch (CDC 2010), which in NED/FRD reads
    b3_des = -f / |f|,   T = -f . b3,   M = -k_R e_R - k_w w + w x J w,
    e_R = 1/2 vee(R_des^T R - R^T R_des).
A mixer inverts the rotor geometry of the vehicle file ([T, L, M, N] = A F) and rotor speeds follow
from F = k Omega^2. It ignores rotor health: it is the controller before a failure, and the
yardstick that shows what a failure does to a vehicle without a fault-tolerant controller.

The per-vehicle law is compiled (numba), like the plant: one control step costs microseconds, and
vehicle k's command does not depend on the batch it is computed in.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from quadfail_controller.base import Controller, Observation
from quadfail_core.compiled import njit
from quadfail_core.kinematics import body_to_ned
from quadfail_core.target import Target
from quadfail_core.vehicle import Vehicle


@dataclass(frozen=True)
class BaselineGains:
    """Gains as natural frequency [rad/s] and damping ratio per loop; they scale with mass and inertia."""

    position_omega: float = 1.2
    position_zeta: float = 0.9
    altitude_omega: float = 2.0
    altitude_zeta: float = 0.8
    altitude_integral: float = 0.5  # 1/s^3, removes steady altitude error from model mismatch
    attitude_omega: float = 12.0
    attitude_zeta: float = 0.8
    yaw_omega: float = 3.0
    yaw_zeta: float = 0.8
    max_tilt_rad: float = 0.6


def allocation_matrix(vehicle: Vehicle) -> np.ndarray:
    """A with [T, L, M, N] = A F for rotor thrusts F (thrust and drag torque only)."""
    x, y = vehicle.rotor_position_m[:, 0], vehicle.rotor_position_m[:, 1]
    return np.stack([np.ones(4), -y, x, -vehicle.rotor_spin * vehicle.moment_constant_m])


# Layout of the packed gain vector the compiled law reads.
(KP_XY, KD_XY, KP_Z, KD_Z, KI_Z, ACCEL_LIMIT, MASS, GRAVITY, JX, JY, JZ, KR_X, KR_Y, KR_Z, KW_X, KW_Y, KW_Z,
 TARGET_X, TARGET_Y, TARGET_Z, HEADING_X, HEADING_Y, THRUST_MAX, THRUST_CONST) = range(24)
MIXER = 24  # 16 entries, row-major inverse of the allocation matrix
N_GAINS = 40


def pack_gains(vehicle: Vehicle, target: Target, g: BaselineGains) -> np.ndarray:
    p = np.zeros(N_GAINS)
    p[KP_XY], p[KD_XY] = g.position_omega**2, 2.0 * g.position_zeta * g.position_omega
    p[KP_Z], p[KD_Z], p[KI_Z] = g.altitude_omega**2, 2.0 * g.altitude_zeta * g.altitude_omega, g.altitude_integral
    p[ACCEL_LIMIT] = vehicle.gravity_mps2 * math.tan(g.max_tilt_rad)
    p[MASS], p[GRAVITY] = vehicle.mass_kg, vehicle.gravity_mps2
    inertia = np.array([vehicle.inertia_xx, vehicle.inertia_yy, vehicle.inertia_zz])
    omega = np.array([g.attitude_omega, g.attitude_omega, g.yaw_omega])
    zeta = np.array([g.attitude_zeta, g.attitude_zeta, g.yaw_zeta])
    p[JX:JZ + 1] = inertia
    p[KR_X:KR_Z + 1] = inertia * omega**2
    p[KW_X:KW_Z + 1] = inertia * 2.0 * zeta * omega
    pack_target(p, target)
    p[THRUST_MAX], p[THRUST_CONST] = vehicle.max_rotor_thrust_n, vehicle.thrust_constant
    p[MIXER:MIXER + 16] = np.linalg.inv(allocation_matrix(vehicle)).ravel()
    return p


def pack_target(p: np.ndarray, target: Target) -> None:
    """Write the target's entries of a packed gain vector in place (the rest does not depend on it)."""
    p[TARGET_X], p[TARGET_Y], p[TARGET_Z] = target.x_m, target.y_m, -target.altitude_m
    p[HEADING_X], p[HEADING_Y] = math.cos(target.yaw_rad), math.sin(target.yaw_rad)


@njit(cache=True, error_model="numpy")
def _baseline_law(s, integral, period, p, out):
    """One vehicle: state s (12,), altitude-error integral (updated in place at integral[0]), command out (4,)."""
    u, v, w, rp, rq, rr = s[0], s[1], s[2], s[3], s[4], s[5]
    r00, r01, r02, r10, r11, r12, r20, r21, r22 = body_to_ned(s[6], s[7], s[8])  # C_body->NED, ZYX
    vn = r00 * u + r01 * v + r02 * w
    ve = r10 * u + r11 * v + r12 * w
    vd = r20 * u + r21 * v + r22 * w
    ex, ey, ez = s[9] - p[TARGET_X], s[10] - p[TARGET_Y], s[11] - p[TARGET_Z]

    integral[0] += ez * period
    ax = -p[KP_XY] * ex - p[KD_XY] * vn
    ay = -p[KP_XY] * ey - p[KD_XY] * ve
    az = -p[KP_Z] * ez - p[KD_Z] * vd - p[KI_Z] * integral[0]
    horizontal = math.hypot(ax, ay)
    scale = min(1.0, p[ACCEL_LIMIT] / max(horizontal, 1e-12))
    fx, fy, fz = p[MASS] * ax * scale, p[MASS] * ay * scale, p[MASS] * az - p[MASS] * p[GRAVITY]

    norm = math.sqrt(fx * fx + fy * fy + fz * fz)
    b3x, b3y, b3z = -fx / norm, -fy / norm, -fz / norm
    hx, hy = p[HEADING_X], p[HEADING_Y]
    b2x, b2y, b2z = -b3z * hy, b3z * hx, b3x * hy - b3y * hx  # b3 x heading, heading = (hx, hy, 0)
    norm = math.sqrt(b2x * b2x + b2y * b2y + b2z * b2z)
    b2x, b2y, b2z = b2x / norm, b2y / norm, b2z / norm
    b1x, b1y, b1z = b2y * b3z - b2z * b3y, b2z * b3x - b2x * b3z, b2x * b3y - b2y * b3x

    thrust = max(-(fx * r02 + fy * r12 + fz * r22), 0.0)
    # e_R = 1/2 vee(Rd^T R - R^T Rd); (Rd^T R)_ij = bi_des . r_j (column j of R)
    m21 = b3x * r01 + b3y * r11 + b3z * r21  # (Rd^T R)[2,1]
    m12 = b2x * r02 + b2y * r12 + b2z * r22  # (Rd^T R)[1,2]
    m02 = b1x * r02 + b1y * r12 + b1z * r22
    m20 = b3x * r00 + b3y * r10 + b3z * r20
    m10 = b2x * r00 + b2y * r10 + b2z * r20
    m01 = b1x * r01 + b1y * r11 + b1z * r21
    er_x, er_y, er_z = 0.5 * (m21 - m12), 0.5 * (m02 - m20), 0.5 * (m10 - m01)
    jx, jy, jz = p[JX], p[JY], p[JZ]
    mx = -p[KR_X] * er_x - p[KW_X] * rp + (rq * jz * rr - rr * jy * rq)
    my = -p[KR_Y] * er_y - p[KW_Y] * rq + (rr * jx * rp - rp * jz * rr)
    mz = -p[KR_Z] * er_z - p[KW_Z] * rr + (rp * jy * rq - rq * jx * rp)

    for i in range(4):
        m = MIXER + 4 * i
        rotor = p[m] * thrust + p[m + 1] * mx + p[m + 2] * my + p[m + 3] * mz
        rotor = min(max(rotor, 0.0), p[THRUST_MAX])
        out[i] = math.sqrt(rotor / p[THRUST_CONST])


@njit(cache=True)
def _baseline_batch(states, integrals, period, p, out):
    for k in range(states.shape[0]):
        _baseline_law(states[k], integrals[k], period, p, out[k])


class BaselineController(Controller):
    name = "baseline"

    def __init__(self, vehicle: Vehicle, target: Target, gains: BaselineGains = BaselineGains()):
        super().__init__(vehicle, target)
        self.gains = gains
        self.packed = pack_gains(vehicle, target, gains)
        self.altitude_error_integral = np.zeros((0, 1))

    def reset(self, n: int) -> None:
        self.altitude_error_integral = np.zeros((n, 1))

    def set_target(self, target: Target) -> None:
        super().set_target(target)
        pack_target(self.packed, target)  # the altitude integral is kept

    def act(self, obs: Observation, period_s: float) -> np.ndarray:
        states = np.ascontiguousarray(obs.state, dtype=float)
        out = np.empty((len(states), 4))
        _baseline_batch(states, self.altitude_error_integral, period_s, self.packed, out)
        return out
