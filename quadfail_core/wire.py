"""What crosses the wire: the 12-state vector as nav_msgs/Odometry carries it, with no ROS import.

The pose is the NED position and the body-FRD-to-NED orientation as a quaternion; the twist is the
body velocity (U V W) and rates (P Q R). A controller in the graph sees the Euler angles recovered
from that quaternion, so `quadfail eval` hands its controllers `observation_from_state(state)`, the
same round trip, and both paths see bit-identical numbers. Time crosses as (sec, nanosec).
"""

from __future__ import annotations

import numpy as np

from quadfail_core.state import N_STATES


def quaternion_from_euler(phi, theta, psi):
    """(w, x, y, z) of Rz(psi) Ry(theta) Rx(phi); arrays broadcast."""
    cr, sr = np.cos(0.5 * phi), np.sin(0.5 * phi)
    cp, sp = np.cos(0.5 * theta), np.sin(0.5 * theta)
    cy, sy = np.cos(0.5 * psi), np.sin(0.5 * psi)
    return (cr * cp * cy + sr * sp * sy,
            sr * cp * cy - cr * sp * sy,
            cr * sp * cy + sr * cp * sy,
            cr * cp * sy - sr * sp * cy)


def euler_from_quaternion(w, x, y, z):
    """(phi, theta, psi) ZYX, psi wrapped to (-pi, pi]."""
    phi = np.arctan2(2.0 * (w * x + y * z), 1.0 - 2.0 * (x * x + y * y))
    theta = np.arcsin(np.clip(2.0 * (w * y - z * x), -1.0, 1.0))
    psi = np.arctan2(2.0 * (w * z + x * y), 1.0 - 2.0 * (y * y + z * z))
    return phi, theta, psi


def observation_from_state(state: np.ndarray) -> np.ndarray:
    """(N, 12) state as a controller receives it from an Odometry message (angles via the quaternion)."""
    state = np.asarray(state, dtype=float).reshape(-1, N_STATES)
    obs = state.copy()
    obs[:, 6], obs[:, 7], obs[:, 8] = euler_from_quaternion(
        *quaternion_from_euler(state[:, 6], state[:, 7], state[:, 8]))
    return obs


def stamp_from_time(time_s: float) -> tuple[int, int]:
    """(sec, nanosec) of a builtin_interfaces/Time, rounded to the nanosecond."""
    total_ns = round(time_s * 1e9)
    return total_ns // 1_000_000_000, total_ns % 1_000_000_000


def time_from_stamp(sec: int, nanosec: int) -> float:
    return sec + nanosec * 1e-9


def wire_time(time_s: float) -> float:
    """The time a node reads back from a stamp of time_s."""
    return time_from_stamp(*stamp_from_time(time_s))
