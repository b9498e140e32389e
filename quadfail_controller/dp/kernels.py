"""Compiled kernels of the DP controller: grid interpolation, Bellman sweeps and the in-flight law.

The in-flight law calls the shared kinematics (`quadfail_core/kinematics.py`); `quadfail_core.compiled`
keeps its cache in step with them.

A grid is D axes of strictly increasing nodes, stored flat: `nodes[starts[d]:starts[d] + counts[d]]`
is axis d; a point's flat index is sum_d i_d * strides[d] (C order). Values outside an axis are
clamped to its end nodes (the table holds its edge value beyond the grid).
"""

from __future__ import annotations

import math

import numpy as np
from numba import prange

from quadfail_core.compiled import njit
from quadfail_core.kinematics import thrust_direction_in_body, up_in_body


@njit(cache=True, error_model="numpy")
def locate(nodes, start, count, x):
    """(cell i, fraction f in [0, 1]) with nodes[i] <= x <= nodes[i+1] along one axis; clamped; NaN -> node 0."""
    lo, hi = nodes[start], nodes[start + count - 1]
    if not (x > lo):  # also NaN
        return 0, 0.0
    if x >= hi:
        return count - 2, 1.0
    a, b = 0, count - 1
    while b - a > 1:
        m = (a + b) // 2
        if nodes[start + m] <= x:
            a = m
        else:
            b = m
    x0 = nodes[start + a]
    return a, (x - x0) / (nodes[start + a + 1] - x0)


@njit(cache=True, parallel=True, error_model="numpy")
def cell_weights(points, nodes, starts, counts, strides, base, frac):
    """For M points (M, D): flat index of the lower cell corner (M,) and per-axis fractions (M, D)."""
    dims = points.shape[1]
    for m in prange(points.shape[0]):
        b = 0
        for d in range(dims):
            i, f = locate(nodes, starts[d], counts[d], points[m, d])
            b += i * strides[d]
            frac[m, d] = f
        base[m] = b


@njit(cache=True, error_model="numpy")
def _expected(value, base, frac, offsets, t, weights):
    """sum over the 2^D cell corners of weight * value, for transition t (weights: scratch, 2^D)."""
    dims = frac.shape[1]
    weights[0] = 1.0
    width = 1
    for d in range(dims):
        f = frac[t, d]
        for c in range(width):
            weights[c + width] = weights[c] * f
            weights[c] *= 1.0 - f
        width *= 2
    b = base[t]
    ev = 0.0
    for c in range(width):
        ev += weights[c] * value[b + offsets[c]]
    return ev


def corner_offsets(strides: np.ndarray) -> np.ndarray:
    """Flat offsets of the 2^D corners of a cell, in the order `_expected` builds their weights."""
    offsets = np.zeros(1, dtype=np.int64)
    for stride in strides:
        offsets = np.concatenate([offsets, offsets + int(stride)])
    return offsets


@njit(cache=True, parallel=True, error_model="numpy")
def bellman_sweep(value, reward, base, frac, offsets, gamma, n_actions, new_value, best):
    """One Bellman backup of every state, V(s) <- max_a [r(s, a) + gamma V(s'(s, a))] (eq. 11), with
    V(s') multilinear on the grid. Transition t = s * n_actions + a. Returns max |V_new - V|."""
    n = value.shape[0]
    change = np.zeros(n)
    for s in prange(n):
        weights = np.empty(offsets.shape[0])
        best_q = -np.inf
        best_a = 0
        for a in range(n_actions):
            t = s * n_actions + a
            q = reward[t] + gamma * _expected(value, base, frac, offsets, t, weights)
            if q > best_q:
                best_q = q
                best_a = a
        new_value[s] = best_q
        best[s] = best_a
        change[s] = abs(best_q - value[s])
    return change.max()


@njit(cache=True, parallel=True, error_model="numpy")
def policy_sweep(value, reward, base, frac, offsets, gamma, n_actions, policy, new_value):
    """V(s) <- r(s, pi(s)) + gamma V(s'(s, pi(s))): an evaluation sweep of a fixed policy (modified
    policy iteration), n_actions times cheaper than a Bellman backup."""
    n = value.shape[0]
    for s in prange(n):
        weights = np.empty(offsets.shape[0])
        t = s * n_actions + policy[s]
        new_value[s] = reward[t] + gamma * _expected(value, base, frac, offsets, t, weights)


# --- the in-flight law -----------------------------------------------------------------------------
# Layout of the packed parameter vector the law reads.
(MASS, GRAVITY, THRUST_CONST, THRUST_MAX, SPEED_MIN, SPEED_MAX, MIN_VERTICAL, TARGET_ALTITUDE,
 TARGET_X, TARGET_Y, HOLD_KP, HOLD_KD, HOLD_MAX_ACCEL, HOLD_KI, ALT_KI, ALT_I_MAX, HOLD_PD_MAX_ACCEL) = range(17)
FRAMES = 17  # then 4 frames (one per physical failed rotor) of FRAME_SIZE numbers each
FRAME_SIZE = 15  # valid, det, S (9, row-major), roles a, b, opposite, failed (4)
N_LAW = FRAMES + 4 * FRAME_SIZE
N_MEMORY = 3  # per-vehicle state of the law: the position loop's integral (x, y), the collective trim


@njit(cache=True, error_model="numpy")
def allocate(vertical, accel, differential, opposite, p, thrust):
    """Thrusts (beside a, beside b, opposite) [N] for a vertical acceleration command [m/s^2], the
    differential F_a - F_b and the opposite rotor's thrust [N], with vertical = -n_z = cos(tilt).

    The collective carries m (g + accel) / cos(tilt); the differential has priority over it where a
    rotor would leave [0, F_max]."""
    fmax = p[THRUST_MAX]
    opposite = min(max(opposite, 0.0), fmax)
    differential = min(max(differential, -fmax), fmax)
    total = p[MASS] * (p[GRAVITY] + accel) / max(vertical, p[MIN_VERTICAL])
    half = 0.5 * abs(differential)
    mean = 0.5 * (total - opposite)
    mean = min(max(mean, half), fmax - half)
    thrust[0] = min(max(mean + 0.5 * differential, 0.0), fmax)
    thrust[1] = min(max(mean - 0.5 * differential, 0.0), fmax)
    thrust[2] = opposite


@njit(cache=True, error_model="numpy")
def speed_of_thrust(thrust, p):
    return min(max(math.sqrt(max(thrust, 0.0) / p[THRUST_CONST]), p[SPEED_MIN]), p[SPEED_MAX])


def pack_table(policy: np.ndarray, nodes: np.ndarray, counts: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """A grid and its policy (points, columns) as one float64 and one int64 array, the form `lookup`
    reads: floats = nodes ++ policy (row-major); ints = dims, columns, node count, counts, starts, strides."""
    counts = np.asarray(counts, dtype=np.int64)
    dims = len(counts)
    starts = np.concatenate([[0], np.cumsum(counts)[:-1]]).astype(np.int64)
    strides = np.array([int(np.prod(counts[d + 1:])) for d in range(dims)], dtype=np.int64)
    policy = np.asarray(policy, dtype=float).reshape(int(np.prod(counts)), -1)
    floats = np.ascontiguousarray(np.concatenate([np.asarray(nodes, dtype=float), policy.ravel()]))
    ints = np.concatenate([[dims, policy.shape[1], len(nodes)], counts, starts, strides]).astype(np.int64)
    return floats, ints


@njit(cache=True, error_model="numpy")
def lookup(floats, ints, x, out, work):
    """Multilinear interpolation of every policy column of a packed table at x; out[:columns].
    work: scratch of at least dims numbers."""
    dims, cols, n_nodes = ints[0], ints[1], ints[2]
    base = 0
    for d in range(dims):
        i, f = locate(floats, ints[3 + dims + d], ints[3 + d], x[d])
        base += i * ints[3 + 2 * dims + d]
        work[d] = f
    for c in range(cols):
        out[c] = 0.0
    for corner in range(1 << dims):
        w = 1.0
        idx = base
        for d in range(dims):
            if (corner >> d) & 1:
                w *= work[d]
                idx += ints[3 + 2 * dims + d]
            else:
                w *= 1.0 - work[d]
        if w != 0.0:
            row = n_nodes + idx * cols
            for c in range(cols):
                out[c] += w * floats[row + c]


@njit(cache=True, error_model="numpy")
def dp_law(s, failed, p, att_f, att_i, alt_f, alt_i, out, work, memory, period):
    """One vehicle, rotor `failed` (0-based) lost: state s (12,) -> rotor speed commands out (4,).
    Two table look-ups (attitude: differential and opposite thrust; altitude: vertical acceleration),
    then the allocation; nothing is searched or simulated. The attitude table's 'up' is the position
    loop's desired thrust direction d seen in the body, n = C^T d (`kinematics.thrust_direction_in_body`);
    with d = up this is the table's own state. The collective adds a trim b to the altitude table's
    vertical acceleration, b' = -ALT_KI (altitude - target), |b| <= ALT_I_MAX, not integrated on
    while the allocation clips the collective the way b would push it (`docs/controllers.md`).
    memory (N_MEMORY,): this vehicle's integrals (the loop's x, y; b), advanced one period.
    work: scratch of 24 numbers."""
    f = FRAMES + failed * FRAME_SIZE
    det = p[f + 1]
    up0, up1, up2 = up_in_body(s[6], s[7])  # the true world up in body axes (not d)
    climb = s[0] * up0 + s[1] * up1 + s[2] * up2
    nb0, nb1, nb2 = thrust_direction_in_body(s, p[TARGET_X], p[TARGET_Y], p[HOLD_KP], p[HOLD_KD], p[HOLD_MAX_ACCEL],
                                             p[GRAVITY], p[HOLD_KI], period, memory, p[HOLD_PD_MAX_ACCEL])
    m = f + 2
    n0 = p[m] * nb0 + p[m + 1] * nb1 + p[m + 2] * nb2  # table frame: n = S n_body, omega = det S omega_body
    n1 = p[m + 3] * nb0 + p[m + 4] * nb1 + p[m + 5] * nb2
    n2 = p[m + 6] * nb0 + p[m + 7] * nb1 + p[m + 8] * nb2
    o0 = det * (p[m] * s[3] + p[m + 1] * s[4] + p[m + 2] * s[5])
    o1 = det * (p[m + 3] * s[3] + p[m + 4] * s[4] + p[m + 5] * s[5])
    o2 = det * (p[m + 6] * s[3] + p[m + 7] * s[4] + p[m + 8] * s[5])
    spin = o0 * n0 + o1 * n1 + o2 * n2
    x, act, scratch, thrust = work[0:5], work[5:8], work[8:16], work[16:19]
    x[0], x[1], x[2], x[3], x[4] = n0, n1, o0 - spin * n0, o1 - spin * n1, spin
    lookup(att_f, att_i, x, act, scratch)  # act[0] differential, act[1] opposite thrust
    differential, opposite = act[0], act[1]
    error = -s[11] - p[TARGET_ALTITUDE]
    x[0], x[1] = error, climb
    lookup(alt_f, alt_i, x, act, scratch)  # act[0] vertical acceleration
    trim = memory[2] if p[ALT_KI] > 0.0 else 0.0
    allocate(-up2, act[0] + trim, differential, opposite, p, thrust)  # lift / thrust = cos(true tilt), d or not
    if p[ALT_KI] > 0.0 and math.isfinite(error):
        wanted = p[MASS] * (p[GRAVITY] + act[0] + trim) / max(-up2, p[MIN_VERTICAL])
        got = thrust[0] + thrust[1] + thrust[2]
        if not ((error < 0.0 and got < wanted) or (error > 0.0 and got > wanted)):  # clipped: hold b
            memory[2] = min(max(trim - p[ALT_KI] * error * period, -p[ALT_I_MAX]), p[ALT_I_MAX])
    r = f + 11
    finite = True
    for i in range(3):
        out[int(p[r + i])] = speed_of_thrust(thrust[i], p)
        finite = finite and math.isfinite(thrust[i])
    out[int(p[r + 3])] = p[SPEED_MIN]
    if not finite:  # a non-finite measurement: hold the level hover split
        allocate(1.0, 0.0, 0.0, 0.0, p, thrust)
        for i in range(3):
            out[int(p[r + i])] = speed_of_thrust(thrust[i], p)


@njit(cache=True, error_model="numpy")
def dp_batch(states, failed, p, att_f, att_i, alt_f, alt_i, out, work, memory, period):
    """`dp_law` for each vehicle k that lost rotor failed[k] >= 0 (0-based); the other rows of out and
    memory (N, N_MEMORY) are not written. Every lost rotor must be one the packed frames cover."""
    for k in range(states.shape[0]):
        if failed[k] >= 0:
            dp_law(states[k], failed[k], p, att_f, att_i, alt_f, alt_i, out[k], work, memory[k], period)


@njit(cache=True, parallel=True, error_model="numpy")
def allocate_many(vertical, accel, differential, opposite, p, speeds):
    """Vectorised `allocate` + `speed_of_thrust` for the build: speeds (M, 3) for rotors a, b, opposite."""
    for m in prange(vertical.shape[0]):
        thrust = np.empty(3)
        allocate(vertical[m], accel[m], differential[m], opposite[m], p, thrust)
        for i in range(3):
            speeds[m, i] = speed_of_thrust(thrust[i], p)
