"""The symmetry that maps any rotor's loss onto one canonical case, rotor 4 lost (`RotorFrame`).

The X layout has two diagonals of opposite spin; a body-frame transform S (a rotation by 180 deg
about z, or a mirror x -> -x or y -> -y) maps the rotor layout onto itself, and a mirror also
reverses every spin, so it swaps the two diagonals. So the loss of rotor k is the loss of rotor 4
seen through S_k: vectors map as S v, angular rates (pseudovectors) as det(S) S omega, and physical
rotor i plays canonical rotor perm[i]. One law built or trained for rotor 4 (the DP table, the DDPG
policy: "canonical frame") serves all four rotors exactly, provided the vehicle itself is symmetric
(inertia, rotor positions and spins map onto themselves); `symmetry_transform` checks that.
Canonical rotors 1 and 2 are beside the lost one, rotor 3 opposite it.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from quadfail_core.vehicle import Vehicle

CANONICAL_ROTOR = 4  # the canonical frame: rotor 4 lost, rotors 1 and 2 beside it, rotor 3 opposite
_CANDIDATES = (np.diag([1.0, 1.0, 1.0]), np.diag([-1.0, -1.0, 1.0]), np.diag([-1.0, 1.0, 1.0]),
               np.diag([1.0, -1.0, 1.0]))


@dataclass(frozen=True)
class RotorFrame:
    """How a vehicle with `failed_rotor` lost is seen in a canonical (or a table's own) frame.

    matrix: S, frame vector = S @ body-frame vector; rates: det(S) S omega.
    roles: physical rotor index (0-based) of the frame's rotors (beside a, beside b, opposite, failed):
    the DP table's differential thrust is F_a - F_b, its third rotor is the opposite one.
    """

    failed_rotor: int  # 1..4, physical
    matrix: np.ndarray  # (3, 3), diagonal
    roles: tuple[int, int, int, int]

    @property
    def det(self) -> float:
        return float(np.linalg.det(self.matrix))

    @property
    def diag(self) -> np.ndarray:
        """(3,) the diagonal of S (every S here is diagonal)."""
        return np.diag(self.matrix).copy()

    @property
    def perm(self) -> np.ndarray:
        """(4,) int: the frame's rotor (0-based) that physical rotor i plays (the inverse of `roles`)."""
        perm = np.empty(4, dtype=np.int64)
        perm[list(self.roles)] = np.arange(4)
        return perm


def opposite_rotor(vehicle: Vehicle, failed_rotor: int) -> int:
    """1-based index of the rotor nearest the mirror image of the failed one through the centre."""
    pos = vehicle.rotor_position_m[:, :2]
    return int(np.argmin(np.linalg.norm(pos + pos[failed_rotor - 1], axis=1))) + 1


def own_frame(vehicle: Vehicle, failed_rotor: int) -> RotorFrame:
    """The vehicle's own body frame, roles by geometry (a DP table built for this rotor, no symmetry)."""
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


def symmetry_frames(vehicle: Vehicle) -> dict[int, RotorFrame]:
    """Physical lost rotor (1..4) -> the frame that maps its loss onto rotor 4's, for every rotor whose
    loss the vehicle's symmetry maps (all four on a symmetric X; only rotor 4 itself on others)."""
    frames = {}
    for rotor in (1, 2, 3, 4):
        frame = symmetry_transform(vehicle, rotor)
        if frame is not None:
            frames[rotor] = frame
    return frames
