"""Frames of the DP controller: the reduced state, and the symmetry that maps any rotor's loss onto one table.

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

Symmetry. The X layout has two diagonals of opposite spin; a body-frame transform S (a rotation by
180 deg about z, or a mirror x -> -x or y -> -y) maps the rotor layout onto itself, and a mirror also
reverses every spin. So the loss of rotor k is the loss of rotor 4 seen through S_k: vectors map as
S v, angular rates (pseudovectors) as det(S) S omega, rotor i plays canonical rotor perm[i]. One table,
built for rotor 4 ("canonical frame"), serves all four rotors exactly, provided the vehicle itself is
symmetric (inertia, rotor positions and spins map onto themselves); `symmetry_transform` checks that.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from quadfail_core.vehicle import Vehicle
from quadfail_core.state import P, PHI, PSI, Q, R, THETA, U, V, W, ZN

CANONICAL_ROTOR = 4  # the table's frame: rotor 4 lost, rotors 1 and 2 beside it, rotor 3 opposite
_CANDIDATES = (np.diag([1.0, 1.0, 1.0]), np.diag([-1.0, -1.0, 1.0]), np.diag([-1.0, 1.0, 1.0]),
               np.diag([1.0, -1.0, 1.0]))


@dataclass(frozen=True)
class RotorFrame:
    """How a vehicle with `failed_rotor` lost is seen in a table's frame.

    matrix: S, table-frame vector = S @ body-frame vector; rates: det(S) S omega.
    roles: physical rotor index (0-based) of table rotors (beside a, beside b, opposite, failed):
    the table's differential thrust is F_a - F_b, its third rotor is the opposite one.
    """

    failed_rotor: int  # 1..4, physical
    matrix: np.ndarray  # (3, 3)
    roles: tuple[int, int, int, int]

    @property
    def det(self) -> float:
        return float(np.linalg.det(self.matrix))


def opposite_rotor(vehicle: Vehicle, failed_rotor: int) -> int:
    """1-based index of the rotor nearest the mirror image of the failed one through the centre."""
    pos = vehicle.rotor_position_m[:, :2]
    return int(np.argmin(np.linalg.norm(pos + pos[failed_rotor - 1], axis=1))) + 1


def own_frame(vehicle: Vehicle, failed_rotor: int) -> RotorFrame:
    """The vehicle's own body frame, roles by geometry (used when the table was built for this rotor)."""
    k = failed_rotor - 1
    o = opposite_rotor(vehicle, failed_rotor) - 1
    a, b = (i for i in range(4) if i not in (k, o))
    return RotorFrame(failed_rotor, np.eye(3), (a, b, o, k))


def symmetry_transform(vehicle: Vehicle, failed_rotor: int, tol: float = 1e-9) -> RotorFrame | None:
    """The body-frame symmetry that maps the loss of `failed_rotor` onto the loss of rotor 4, or None
    when the vehicle has none (asymmetric inertia or layout)."""
    pos, spin = vehicle.rotor_position_m, vehicle.rotor_spin
    inertia = np.array([[vehicle.inertia_xx, 0.0, vehicle.inertia_xz], [0.0, vehicle.inertia_yy, 0.0],
                        [vehicle.inertia_xz, 0.0, vehicle.inertia_zz]])
    scale = max(np.abs(pos).max(), 1e-12)
    for s in _CANDIDATES:
        det = float(np.linalg.det(s))
        if not np.allclose(s @ inertia @ s.T, inertia, rtol=tol, atol=tol * np.abs(inertia).max()):
            continue
        mapped = pos @ s.T
        perm = []  # perm[i] = the rotor that rotor i lands on
        for i in range(4):
            hit = np.flatnonzero(np.linalg.norm(pos - mapped[i], axis=1) <= tol * scale * 10)
            if len(hit) != 1 or spin[hit[0]] != det * spin[i]:
                break
            perm.append(int(hit[0]))
        else:
            if perm[failed_rotor - 1] != CANONICAL_ROTOR - 1:
                continue
            inverse = [perm.index(j) for j in range(4)]  # physical rotor playing canonical rotor j
            return RotorFrame(failed_rotor, s.copy(), (inverse[0], inverse[1], inverse[2], inverse[3]))
    return None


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
