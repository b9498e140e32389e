"""Kinematics of the ZYX Euler attitude (the paper's angles, `state.py`): compiled once, for every kernel.

The body->NED rotation, the world 'up' seen in the body, and the thrust direction a position loop
asks for, as numba functions that the controllers' kernels call (numba inlines them: the compiled
code is the same as when each kernel wrote these lines itself). Each keeps the exact order of
operations the kernels had, so their numbers are the same to the bit. `quadfail_core.compiled` makes
a caller's cache follow changes here.

The plant (`quadfail_sim/dynamics.py`) writes its navigation equations in Stevens & Lewis' order,
u c(theta) c(psi) + ..., which rounds differently from C @ v: it keeps its own lines, and its bits.
"""

from __future__ import annotations

import math

import numpy as np

from quadfail_core.compiled import njit


@njit(cache=True, error_model="numpy")
def body_to_ned(phi, theta, psi):
    """C_body->NED = Rz(psi) Ry(theta) Rx(phi) as its nine entries, row-major (c00, c01, ..., c22)."""
    cph, sph, cth, sth = math.cos(phi), math.sin(phi), math.cos(theta), math.sin(theta)
    cps, sps = math.cos(psi), math.sin(psi)
    return (cth * cps, sph * sth * cps - cph * sps, cph * sth * cps + sph * sps,
            cth * sps, sph * sth * sps + cph * cps, cph * sth * sps - sph * cps,
            -sth, sph * cth, cph * cth)


@njit(cache=True, error_model="numpy")
def up_in_body(phi, theta):
    """The world 'up' unit vector in body axes, n = C_body->NED^T (0, 0, -1)
    = (sin theta, -sin phi cos theta, -cos phi cos theta)."""
    sph, cph, sth, cth = math.sin(phi), math.cos(phi), math.sin(theta), math.cos(theta)
    return sth, -sph * cth, -cph * cth


@njit(cache=True, error_model="numpy")
def thrust_direction_in_body(s, target_x, target_y, kp, kd, max_accel, gravity, ki, period, integral, pd_max_accel):
    """C^T d: the position loop's desired thrust direction d (`quadfail_controller/position_hold.py`)
    seen in the body, for the measured state s (12,). a = a_pd + a_I, a_pd = Kp e - Kd v (world,
    horizontal, e = target - position) limited to |a_pd| <= pd_max_accel, |a| <= max_accel,
    d = (a_x, a_y, -g) / |.| in NED; d = up (0, 0, -1) at rest over the target with a_I = 0, and
    where position or velocity are not finite.
    integral (2,): this vehicle's a_I [m/s^2, world x, y], advanced here by one period after it was
    used: a_I += ki a_pd period (ki = 1 / integral time), except while the tilt limit holds the
    command (conditional integration: with |a_I| <= max_accel, which is kept, a saturated command
    always has a_pd . a > 0, so any step would push it further out).
    ki = 0: the PD loop, integral neither read nor written."""
    c00, c01, c02, c10, c11, c12, c20, c21, c22 = body_to_ned(s[6], s[7], s[8])
    vx = c00 * s[0] + c01 * s[1] + c02 * s[2]  # world (NED) velocity
    vy = c10 * s[0] + c11 * s[1] + c12 * s[2]
    ax = kp * (target_x - s[9]) - kd * vx
    ay = kp * (target_y - s[10]) - kd * vy
    pd = math.sqrt(ax * ax + ay * ay)
    if pd > pd_max_accel:  # what a position error alone may ask (transients); the integral adds the rest
        ax, ay = ax * pd_max_accel / pd, ay * pd_max_accel / pd
    pdx, pdy = ax, ay
    if ki > 0.0:
        ax += integral[0]
        ay += integral[1]
    size = math.sqrt(ax * ax + ay * ay)
    finite = math.isfinite(size)
    if not finite:
        ax, ay, size = 0.0, 0.0, 0.0
    saturated = size > max_accel
    if saturated:  # limit the tilt, keeping the direction
        ax, ay = ax * max_accel / size, ay * max_accel / size
    if ki > 0.0 and finite and not saturated:
        ix, iy = integral[0] + ki * pdx * period, integral[1] + ki * pdy * period
        isize = math.sqrt(ix * ix + iy * iy)
        if isize > max_accel:
            ix, iy = ix * max_accel / isize, iy * max_accel / isize
        integral[0], integral[1] = ix, iy
    norm = math.sqrt(ax * ax + ay * ay + gravity * gravity)
    d0, d1, d2 = ax / norm, ay / norm, -gravity / norm
    return (c00 * d0 + c10 * d1 + c20 * d2, c01 * d0 + c11 * d1 + c21 * d2, c02 * d0 + c12 * d1 + c22 * d2)


def rotation_body_to_ned(phi: float, theta: float, psi: float) -> np.ndarray:
    """C_body->NED for ZYX Euler angles as the product Rz(psi) Ry(theta) Rx(phi): the plain-numpy
    reference (tests check the compiled equations against it)."""
    cph, sph, cth, sth, cps, sps = np.cos(phi), np.sin(phi), np.cos(theta), np.sin(theta), np.cos(psi), np.sin(psi)
    rz = np.array([[cps, -sps, 0.0], [sps, cps, 0.0], [0.0, 0.0, 1.0]])
    ry = np.array([[cth, 0.0, sth], [0.0, 1.0, 0.0], [-sth, 0.0, cth]])
    rx = np.array([[1.0, 0.0, 0.0], [0.0, cph, -sph], [0.0, sph, cph]])
    return rz @ ry @ rx
