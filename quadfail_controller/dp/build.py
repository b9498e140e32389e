"""The offline build: transition models from the plant, Bellman backups to convergence, a policy table.

Two dynamic programmes over the post-failure dynamics, both in the table frame (rotor 4 lost; see
`symmetry.py`), both with transitions simulated through the plant (`quadfail_sim.BatchSimulator`, the
same RK4, motor, rotor and drag models that the evaluation flies), one control period per DP step:

attitude   state (n_x, n_y, w_x, w_y, s): where 'up' is in the body, the tilting rate, the spin about
           the vertical. Action: the differential thrust F_a - F_b of the two rotors beside the lost
           one and the thrust of the opposite rotor. Each grid point x action is one plant run of one
           control period, from the grid state, with the collective set to carry the weight.
altitude   state (e, c): altitude error and climb rate. Action: a vertical acceleration command.
           The plant is translation invariant in altitude, so the transitions are simulated once per
           climb-rate node x action (vehicle level, spinning at the plant's own equilibrium rate) and
           shifted along e.

Value iteration V(s) <- max_a [r(s, a) + gamma V(s')] (the paper's eq. 11) with V(s') multilinear on
the grid, as modified policy iteration (each Bellman backup is followed by cheap evaluation sweeps of
the greedy policy; the residual reported is the Bellman residual max |T V - V| of each backup). The
greedy action of each grid point is the table; in flight it is interpolated (multilinear).

Everything is deterministic: the plant runs vehicle by vehicle, the sweeps state by state.
"""

from __future__ import annotations

import time
from collections.abc import Callable
from dataclasses import asdict, dataclass, field
from typing import Any, Protocol

import numpy as np
from tqdm import tqdm

from quadfail_controller.dp import kernels
from quadfail_controller.dp.frame import climb_rate, reduced_attitude, state_from_reduced
from quadfail_controller.dp.law import law_params
from quadfail_controller.reward import AltitudeRateReward, SwitchedReward
from quadfail_controller.symmetry import CANONICAL_ROTOR, RotorFrame, own_frame, symmetry_transform
from quadfail_core.state import N_STATES, ZN, P, Q, R
from quadfail_core.vehicle import Vehicle
from quadfail_sim.simulator import BatchSimulator

CHUNK = 100_000  # plant runs per BatchSimulator call (memory, progress)
REWARDS = ("ours", "altitude_rate", "switched")


def symmetric_nodes(limit: float, count: int, power: float) -> list[float]:
    """count nodes on [-limit, limit], symmetric, denser near 0 for power > 1 (x = limit sign(u) |u|^power)."""
    u = np.linspace(-1.0, 1.0, count)
    return [float(x) for x in limit * np.sign(u) * np.abs(u) ** power]


@dataclass(frozen=True)
class AttitudeSpec:
    tilt_nodes: tuple = tuple(symmetric_nodes(0.7, 13, 1.6))  # n_x and n_y
    rate_nodes: tuple = tuple(symmetric_nodes(8.0, 13, 1.6))  # w_x and w_y [rad/s]
    spin_nodes: tuple = (-3.0, 1.0, 5.0, 9.0, 13.0, 16.0, 19.0, 23.0)  # s [rad/s]; the plant settles near 18.7
    differential_n: tuple = (-3.0, -1.5, -0.6, -0.2, 0.0, 0.2, 0.6, 1.5, 3.0)  # F_a - F_b [N]
    opposite_n: tuple = (0.0, 1.0)  # opposite rotor thrust [N]
    gamma: float = 0.98


@dataclass(frozen=True)
class AltitudeSpec:
    error_nodes: tuple = tuple(symmetric_nodes(20.0, 41, 2.0))  # altitude - target [m]
    climb_nodes: tuple = tuple(symmetric_nodes(8.0, 33, 2.0))  # [m/s]
    accel_mps2: tuple = (-8.0, -5.0, -3.0, -2.0, -1.0, -0.5, -0.2, 0.0, 0.2, 0.5, 1.0, 2.0, 3.0, 5.0)
    gamma: float = 0.995


@dataclass(frozen=True)
class OursWeights:
    """Our reward (the one the shipped table uses), per sub-problem, on the state after the step:
    attitude  -(|n_xy|/tilt_scale)^2 - rate_weight |w|^2 - differential_weight d^2 - opposite_weight F_o
    altitude  -huber(e / error_scale) - climb_weight c^2 - accel_weight a^2
    Tilt is what costs lift; a small price on the tilting rate and the actions keeps the table calm."""

    tilt_scale: float = 0.1
    rate_weight: float = 0.01
    differential_weight: float = 0.05
    opposite_weight: float = 0.05
    error_scale_m: float = 1.0
    climb_weight: float = 0.1
    accel_weight: float = 0.005


@dataclass(frozen=True)
class BuildConfig:
    reward: str = "ours"
    attitude: AttitudeSpec = field(default_factory=AttitudeSpec)
    altitude: AltitudeSpec = field(default_factory=AltitudeSpec)
    ours: OursWeights = field(default_factory=OursWeights)
    control_period_s: float = 0.01
    sim_step_s: float = 0.002
    min_vertical: float = 0.5  # the collective is capped at weight / min_vertical
    tolerance: float = 1e-6  # stop when the Bellman residual falls below tolerance * max |V|
    max_backups: int = 400
    evaluation_sweeps: int = 10  # policy-evaluation sweeps after each Bellman backup (0: plain VI)

    def to_dict(self) -> dict:
        return asdict(self)

    @classmethod
    def small(cls, reward: str = "ours") -> BuildConfig:
        """A coarse grid that builds in seconds (tests)."""
        return cls(reward=reward, attitude=AttitudeSpec(
            tilt_nodes=tuple(symmetric_nodes(0.6, 7, 1.5)), rate_nodes=tuple(symmetric_nodes(8.0, 7, 1.5)),
            spin_nodes=(-2.0, 6.0, 14.0, 19.0, 24.0), differential_n=(-2.0, -0.5, 0.0, 0.5, 2.0), opposite_n=(0.0,)),
            altitude=AltitudeSpec(error_nodes=tuple(symmetric_nodes(20.0, 21, 2.0)),
                                  climb_nodes=tuple(symmetric_nodes(8.0, 17, 2.0)),
                                  accel_mps2=(-5.0, -2.0, -0.5, 0.0, 0.5, 2.0, 5.0)),
            max_backups=200)


class Grid:
    """D axes of increasing nodes, flattened for the kernels (C order: last axis fastest)."""

    def __init__(self, axes):
        self.axes = [np.asarray(a, dtype=float) for a in axes]
        for i, a in enumerate(self.axes):
            if a.ndim != 1 or len(a) < 2 or not np.all(np.diff(a) > 0) or not np.all(np.isfinite(a)):
                raise ValueError(f"grid axis {i} must hold at least 2 finite, strictly increasing nodes")
        self.counts = np.array([len(a) for a in self.axes], dtype=np.int64)
        self.starts = np.concatenate([[0], np.cumsum(self.counts)[:-1]]).astype(np.int64)
        self.nodes = np.concatenate(self.axes)
        self.strides = np.array([int(np.prod(self.counts[d + 1:])) for d in range(len(self.axes))], dtype=np.int64)
        self.size = int(np.prod(self.counts))
        self.offsets = kernels.corner_offsets(self.strides)

    def mesh(self) -> np.ndarray:
        """(size, D) every grid point, in flat-index order."""
        return np.stack(np.meshgrid(*self.axes, indexing="ij"), axis=-1).reshape(-1, len(self.axes))

    def weights(self, points: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        base = np.empty(len(points), dtype=np.int64)
        frac = np.empty((len(points), len(self.axes)), dtype=np.float32)
        kernels.cell_weights(np.ascontiguousarray(points, dtype=float), self.nodes, self.starts, self.counts,
                             self.strides, base, frac)
        return base, frac


def table_frame(vehicle: Vehicle, rotor: int) -> tuple[RotorFrame, bool]:
    """The frame a table for `rotor` is built in, and whether it is the shared symmetric frame."""
    sym = symmetry_transform(vehicle, rotor)
    if sym is not None:
        return sym, True
    return own_frame(vehicle, rotor), False


def _to_body(frame: RotorFrame, att: np.ndarray) -> np.ndarray:
    """Table-frame reduced attitude -> the same attitude in the failed vehicle's own body axes."""
    s = frame.matrix
    nz = -np.sqrt(np.clip(1.0 - att[:, 0] ** 2 - att[:, 1] ** 2, 1e-6, 1.0))
    n = np.stack([att[:, 0], att[:, 1], nz], axis=1)
    wz = -(att[:, 2] * att[:, 0] + att[:, 3] * att[:, 1]) / nz
    omega = np.stack([att[:, 2], att[:, 3], wz], axis=1) + att[:, 4:5] * n
    n_body = n @ s  # S^T n (row vectors)
    omega_body = frame.det * omega @ s
    spin = np.sum(omega_body * n_body, axis=1)
    w = omega_body - spin[:, None] * n_body
    return np.stack([n_body[:, 0], n_body[:, 1], w[:, 0], w[:, 1], spin], axis=1)


def _fly_one_period(vehicle, frame, states, speeds3, config, substeps_periods=1):
    """Run the plant from `states` (M, 12) with the table rotors a, b, opposite at `speeds3` (M, 3)
    (motors settled there, failed rotor stopped) for `substeps_periods` control periods; (M, 12) after."""
    out = np.empty_like(states)
    a, b, o, k = frame.roles
    for i in range(0, len(states), CHUNK):
        j = min(len(states), i + CHUNK)
        cmd = np.zeros((j - i, 4))
        cmd[:, a], cmd[:, b], cmd[:, o] = speeds3[i:j, 0], speeds3[i:j, 1], speeds3[i:j, 2]
        cmd[:, k] = vehicle.rotor_speed_min_radps
        sim = BatchSimulator(vehicle, j - i, step_s=config.sim_step_s)
        sim.reset(states[i:j], cmd)
        health = np.ones((j - i, 4))
        health[:, k] = 0.0
        sim.set_effectiveness(health)
        for _ in range(substeps_periods):
            sim.step(cmd, config.control_period_s)
        out[i:j] = sim.state
    return out


def equilibrium_spin(vehicle: Vehicle, frame: RotorFrame, config: BuildConfig, seconds: float = 12.0) -> float:
    """The spin about the vertical [rad/s, table frame] at which the level vehicle settles on the two rotors
    beside the lost one carrying the weight (drag torque against body and rotor drag), from the plant."""
    p = law_params(vehicle, min_vertical=config.min_vertical)
    speeds = np.empty((1, 3))
    kernels.allocate_many(np.ones(1), np.zeros(1), np.zeros(1), np.zeros(1), p, speeds)
    state = np.zeros((1, N_STATES))
    state[0, ZN] = -1000.0
    after = _fly_one_period(vehicle, frame, state, speeds, config, round(seconds / config.control_period_s))
    return float(reduced_attitude(after, frame.matrix)[0, 4])


def attitude_reward(config: BuildConfig, after: np.ndarray, att_next: np.ndarray, actions: np.ndarray,
                    frame: RotorFrame) -> np.ndarray:
    """Reward of each attitude transition, scored on the state after it (the paper's convention)."""
    omega = frame.det * after[:, [P, Q, R]] @ frame.matrix.T  # table-frame body rates
    if config.reward == "ours":
        w = config.ours
        return -((att_next[:, 0] ** 2 + att_next[:, 1] ** 2) / w.tilt_scale ** 2
                 + w.rate_weight * (att_next[:, 2] ** 2 + att_next[:, 3] ** 2)
                 + w.differential_weight * actions[:, 0] ** 2 + w.opposite_weight * actions[:, 1])
    if config.reward == "altitude_rate":  # eq. 12 with the altitude at its target: its rate terms
        rate = AltitudeRateReward()
        return -(rate.roll_rate_weight * np.abs(omega[:, 0]) + rate.pitch_rate_weight * np.abs(omega[:, 1])
                 + rate.yaw_rate_weight * np.abs(omega[:, 2]))
    if config.reward == "switched":  # eq. 13-14 with the altitude at its target
        switched = SwitchedReward()
        yaw = np.abs(omega[:, 2])
        return np.where(yaw < switched.yaw_rate_threshold_radps, 0.0, -switched.yaw_rate_weight * yaw)
    raise ValueError(f"unknown reward {config.reward!r}; choose one of {', '.join(REWARDS)}")


def altitude_reward(config: BuildConfig, error: np.ndarray, climb: np.ndarray, accel: np.ndarray) -> np.ndarray:
    if config.reward == "ours":
        w = config.ours
        x = np.abs(error) / w.error_scale_m
        huber = np.where(x < 1.0, x * x, 2.0 * x - 1.0)
        return -(huber + w.climb_weight * climb ** 2 + w.accel_weight * accel ** 2)
    if config.reward == "altitude_rate":  # eq. 12 with the rates at their targets: its altitude term
        return -AltitudeRateReward().altitude_weight * np.abs(error)
    if config.reward == "switched":  # eq. 13 (the yaw rate at its target, 0, is under the threshold)
        return -SwitchedReward().altitude_weight * np.abs(error)
    raise ValueError(f"unknown reward {config.reward!r}; choose one of {', '.join(REWARDS)}")


@dataclass
class Solution:
    value: np.ndarray
    best: np.ndarray
    residuals: list[float]
    backups: int
    converged: bool


def value_iteration(grid: Grid, base, frac, reward, n_actions, gamma, config: BuildConfig, label: str,
                    progress: bool = True) -> Solution:
    """Bellman backups (each followed by `evaluation_sweeps` evaluation sweeps of the greedy policy) until
    the Bellman residual max |T V - V| falls below tolerance * max |V|."""
    value = np.zeros(grid.size)
    new = np.empty(grid.size)
    best = np.zeros(grid.size, dtype=np.int64)
    residuals: list[float] = []
    bar = tqdm(total=config.max_backups, desc=f"{label} backups", unit="backup", disable=not progress, leave=True)
    converged = False
    for _ in range(config.max_backups):
        residual = kernels.bellman_sweep(value, reward, base, frac, grid.offsets, gamma, n_actions, new, best)
        value, new = new, value
        residuals.append(float(residual))
        scale = max(float(np.abs(value).max()), 1e-12)
        bar.set_postfix(residual=f"{residual:.3g}", relative=f"{residual / scale:.2g}")
        bar.update(1)
        if residual <= config.tolerance * scale:
            converged = True
            break
        for _ in range(config.evaluation_sweeps):
            kernels.policy_sweep(value, reward, base, frac, grid.offsets, gamma, n_actions, best, new)
            value, new = new, value
    bar.close()
    return Solution(value, best, residuals, len(residuals), converged)


def attitude_grid(config: BuildConfig) -> tuple[Grid, np.ndarray]:
    spec = config.attitude
    grid = Grid([spec.tilt_nodes, spec.tilt_nodes, spec.rate_nodes, spec.rate_nodes, spec.spin_nodes])
    actions = np.array([(d, f) for d in spec.differential_n for f in spec.opposite_n], dtype=float)
    return grid, actions


def attitude_transitions(vehicle: Vehicle, frame: RotorFrame, config: BuildConfig, i: int, j: int):
    """The transitions of grid points i..j-1, each with every action (plant runs i*A .. j*A - 1):
    ((base, frac, reward), vehicle-steps flown). A pure function of its arguments: the build may run the
    chunks anywhere (a Ray cluster, `mapper`) and still get the same table."""
    grid, actions = attitude_grid(config)
    n_actions = len(actions)
    p = law_params(vehicle, min_vertical=config.min_vertical)
    att = np.repeat(grid.mesh()[i:j], n_actions, axis=0)
    act = np.tile(actions, (j - i, 1))
    states = state_from_reduced(_to_body(frame, att))
    vertical = np.cos(states[:, 6]) * np.cos(states[:, 7])
    speeds = np.empty((len(att), 3))
    kernels.allocate_many(vertical, np.zeros(len(att)), act[:, 0], act[:, 1], p, speeds)
    after = _fly_one_period(vehicle, frame, states, speeds, config)
    nxt = reduced_attitude(after, frame.matrix)
    base, frac = grid.weights(nxt)
    steps = len(att) * round(config.control_period_s / config.sim_step_s)
    return (base, frac, attitude_reward(config, after, nxt, act, frame)), steps


class Mapper(Protocol):
    """Runs fn(*call) for every call somewhere (quadfail_eval.cluster.Cluster.map_spans: on Ray); each
    call covers the plant runs spans[k] = (first, count) of `what`. Returns the values, in call order."""

    def __call__(self, fn: Callable[..., tuple[Any, int]], calls: list[tuple], spans: list[tuple[int, int]],
                 what: str) -> list[Any]: ...


def build_attitude(vehicle, frame, config: BuildConfig, progress=True, mapper: Mapper | None = None,
                   chunk_runs: int = CHUNK):
    spec = config.attitude
    grid, actions = attitude_grid(config)
    n_actions = len(actions)
    base = np.empty(grid.size * n_actions, dtype=np.int64)
    frac = np.empty((grid.size * n_actions, 5), dtype=np.float32)
    reward = np.empty(grid.size * n_actions)
    per_chunk = max(1, chunk_runs // n_actions)
    chunks = [(i, min(grid.size, i + per_chunk)) for i in range(0, grid.size, per_chunk)]
    if mapper is not None:
        calls = [(vehicle, frame, config, i, j) for i, j in chunks]
        spans = [(i * n_actions, (j - i) * n_actions) for i, j in chunks]
        values = mapper(attitude_transitions, calls, spans, "dp attitude transitions")
    bar = tqdm(total=grid.size * n_actions, desc="attitude transitions", unit="plant run",
               disable=not progress or mapper is not None, unit_scale=True, leave=True)
    for k, (i, j) in enumerate(chunks):
        b, f, r = attitude_transitions(vehicle, frame, config, i, j)[0] if mapper is None else values[k]
        t0, t1 = i * n_actions, j * n_actions
        base[t0:t1], frac[t0:t1], reward[t0:t1] = b, f, r
        bar.update(t1 - t0)
    bar.close()
    solution = value_iteration(grid, base, frac, reward, n_actions, spec.gamma, config, "attitude", progress)
    policy = actions[solution.best]
    return grid, actions, policy, solution


def build_altitude(vehicle, frame, config: BuildConfig, spin: float, progress=True):
    spec = config.altitude
    grid = Grid([spec.error_nodes, spec.climb_nodes])
    actions = np.array(spec.accel_mps2, dtype=float)
    n_actions = len(actions)
    climbs = np.asarray(spec.climb_nodes)
    p = law_params(vehicle, min_vertical=config.min_vertical)
    c = np.repeat(climbs, n_actions)
    a = np.tile(actions, len(climbs))
    att = np.zeros((len(c), 5))
    att[:, 4] = spin
    states = state_from_reduced(_to_body(frame, att), altitude_m=1000.0, climb_mps=c)
    speeds = np.empty((len(c), 3))
    kernels.allocate_many(np.ones(len(c)), a, np.zeros(len(c)), np.zeros(len(c)), p, speeds)
    after = _fly_one_period(vehicle, frame, states, speeds, config)
    rise = (-after[:, ZN]) - 1000.0
    climb_after = climb_rate(after)
    # shift along the error axis: point (e, c) with action a goes to (e + rise(c, a), climb_after(c, a))
    errors = np.asarray(spec.error_nodes)
    e_next = (errors[:, None] + rise[None, :]).reshape(-1)
    c_next = np.tile(climb_after, len(errors))
    a_all = np.tile(a, len(errors))
    base, frac = grid.weights(np.stack([e_next, c_next], axis=1))
    reward = altitude_reward(config, e_next, c_next, a_all)
    solution = value_iteration(grid, base, frac, reward, n_actions, spec.gamma, config, "altitude", progress)
    policy = actions[solution.best][:, None]
    return grid, actions, policy, solution


def build_table(vehicle: Vehicle, rotor: int = CANONICAL_ROTOR, config: BuildConfig = BuildConfig(),
                progress: bool = True, mapper: Mapper | None = None, chunk_runs: int = CHUNK):
    """Build the attitude and altitude tables for `vehicle` without `rotor`; returns a `Table`.
    `mapper` runs the attitude transitions' chunks of `chunk_runs` plant runs (e.g. on a Ray cluster);
    the table is the same, bit for bit."""
    from quadfail_controller.dp.table import FORMAT, FORMAT_VERSION, Table, vehicle_parameters
    from quadfail_core.version import software_version

    if config.reward not in REWARDS:
        raise ValueError(f"unknown reward {config.reward!r}; choose one of {', '.join(REWARDS)}")
    if rotor not in (1, 2, 3, 4):
        raise ValueError(f"rotor must be 1..4, got {rotor}")
    started = time.perf_counter()
    frame, symmetric = table_frame(vehicle, rotor)
    spin = equilibrium_spin(vehicle, frame, config)
    att_grid, att_actions, att_policy, att = build_attitude(vehicle, frame, config, progress, mapper, chunk_runs)
    alt_grid, alt_actions, alt_policy, alt = build_altitude(vehicle, frame, config, spin, progress)
    seconds = time.perf_counter() - started

    def summary(sol: Solution, gamma):
        scale = float(np.abs(sol.value).max())
        return {"backups": sol.backups, "evaluation_sweeps_per_backup": config.evaluation_sweeps,
                "converged": sol.converged, "final_residual": sol.residuals[-1],
                "final_relative_residual": sol.residuals[-1] / max(scale, 1e-12), "gamma": gamma,
                "value_range": [float(sol.value.min()), float(sol.value.max())],
                "error_bound": gamma / (1.0 - gamma) * sol.residuals[-1]}

    meta = {
        "format": FORMAT, "format_version": FORMAT_VERSION,
        "vehicle": {"name": vehicle.name, "parameters": vehicle_parameters(vehicle)},
        "failed_rotor": rotor, "symmetric_frame": symmetric,
        "covers_rotors": [k for k in (1, 2, 3, 4) if k == rotor or (symmetric and symmetry_transform(vehicle, k))],
        "frame": {"matrix": frame.matrix.tolist(), "roles_0based": list(frame.roles),
                  "description": "table frame = the loss of rotor 4; rotors a, b beside it, o opposite"
                  if symmetric else f"the vehicle's own body frame, rotor {rotor} lost"},
        "control_period_s": config.control_period_s, "sim_step_s": config.sim_step_s,
        "min_vertical": config.min_vertical, "equilibrium_spin_radps": spin,
        "attitude": {"state": ["n_x", "n_y", "w_x", "w_y", "s"],
                     "actions": ["differential_thrust_n (F_a - F_b)", "opposite_thrust_n"],
                     "points": att_grid.size, "action_count": len(att_actions), **summary(att, config.attitude.gamma)},
        "altitude": {"state": ["altitude_error_m", "climb_rate_mps"], "actions": ["vertical_accel_mps2"],
                     "points": alt_grid.size, "action_count": len(alt_actions), **summary(alt, config.altitude.gamma)},
        "reward": {"name": config.reward, "ours": asdict(config.ours) if config.reward == "ours" else None},
        "config": config.to_dict(),
        "build": {"seconds": seconds, "utc": time.strftime("%Y-%m-%dT%H:%M:%SZ", time.gmtime()),
                  "software_version": software_version()},
    }
    arrays = {
        "attitude_nodes": att_grid.nodes, "attitude_counts": att_grid.counts,
        "attitude_policy": np.ascontiguousarray(att_policy), "attitude_value": att.value,
        "attitude_actions": att_actions, "attitude_residuals": np.array(att.residuals),
        "altitude_nodes": alt_grid.nodes, "altitude_counts": alt_grid.counts,
        "altitude_policy": np.ascontiguousarray(alt_policy), "altitude_value": alt.value,
        "altitude_actions": alt_actions, "altitude_residuals": np.array(alt.residuals),
    }
    return Table(arrays, meta)
