"""The DP controller's reduced state, in the table's frame.

Reduced attitude (why: the README's "DP controller" section). With a rotor gone the body spins; what
decides the lift is where the thrust axis points, so the state is the world 'up' unit vector seen in
the body frame, n = C_body->NED^T (0, 0, -1) = (sin theta, -sin phi cos theta, -cos phi cos theta),
and the body rates split into the spin about that vertical, s = omega . n, and the tilting rate
w = omega - s n (the part of omega that moves n in the world). (n_x, n_y, w_x, w_y, s) is the
attitude table's state: five numbers for the twelve, yaw and position dropped, because nothing in
the dynamics of the thrust direction depends on them. n_z and w_z follow from |n| = 1 and w . n = 0.
Altitude has its own table over (altitude error, climb rate). Nor do they depend on which fixed world
direction n stands for: in flight the position loop hands the table n = C^T d, d the thrust direction
it wants (`quadfail_controller/position_hold.py`); the table is built, and these functions compute,
with d = up.

Symmetry: any rotor's loss is seen as rotor 4's through the body-frame map of
`quadfail_controller/symmetry.py`, whose matrix S these functions take.
"""

from __future__ import annotations

import numpy as np

from quadfail_core.state import PHI, PSI, THETA, ZN, P, Q, R, U, V, W


def up_in_body(state: np.ndarray) -> np.ndarray:
    """(N, 3) world 'up' unit vector in body axes, n = C^T (0, 0, -1)."""
    phi, theta = state[:, PHI], state[:, THETA]
    return np.stack([np.sin(theta), -np.sin(phi) * np.cos(theta), -np.cos(phi) * np.cos(theta)], axis=1)


def climb_rate(state: np.ndarray) -> np.ndarray:
    """(N,) vertical speed up [m/s] (minus the NED down rate of the body velocity)."""
    n = up_in_body(state)
    return state[:, U] * n[:, 0] + state[:, V] * n[:, 1] + state[:, W] * n[:, 2]


def reduced_attitude(state: np.ndarray, matrix: np.ndarray | None = None) -> np.ndarray:
    """(N, 5) table attitude state (n_x, n_y, w_x, w_y, s) of (N, 12) body states, in the table frame S."""
    matrix = np.eye(3) if matrix is None else matrix
    det = np.linalg.det(matrix)
    n = up_in_body(state) @ matrix.T
    omega = det * state[:, [P, Q, R]] @ matrix.T
    s = np.sum(omega * n, axis=1)
    w = omega - s[:, None] * n
    return np.stack([n[:, 0], n[:, 1], w[:, 0], w[:, 1], s], axis=1)


def state_from_reduced(att: np.ndarray, altitude_m: float = 100.0, climb_mps: np.ndarray | float = 0.0) -> np.ndarray:
    """(N, 12) body states (table frame, heading 0, at rest horizontally) with the given reduced attitude
    and climb rate: the inverse of `reduced_attitude` up to yaw and position."""
    att = np.atleast_2d(att)
    nx, ny, wx, wy, s = att.T
    horizontal = np.minimum(np.hypot(nx, ny), 0.999)
    scale = np.where(np.hypot(nx, ny) > 0, horizontal / np.maximum(np.hypot(nx, ny), 1e-300), 1.0)
    nx, ny = nx * scale, ny * scale
    nz = -np.sqrt(1.0 - nx * nx - ny * ny)
    wz = -(wx * nx + wy * ny) / nz
    state = np.zeros((len(att), 12))
    state[:, P], state[:, Q], state[:, R] = wx + s * nx, wy + s * ny, wz + s * nz
    state[:, THETA] = np.arcsin(nx)
    state[:, PHI] = np.arctan2(-ny, -nz)
    state[:, PSI] = 0.0
    climb = np.broadcast_to(np.asarray(climb_mps, dtype=float), (len(att),))
    n = np.stack([nx, ny, nz], axis=1)
    state[:, [U, V, W]] = climb[:, None] * n  # velocity straight up (or down)
    state[:, ZN] = -altitude_m
    return state
