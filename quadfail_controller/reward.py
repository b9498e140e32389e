"""Rewards for learning controllers: small, pluggable, batched.

A reward is any callable

    reward(state, action, next_state, target) -> (N,) float64

with `state` and `next_state` (N, 12) the true plant states before and after one control period
(paper order, `quadfail_core.state`), `action` (N, 4) the rotor-speed command [rad/s] as the agent
gave it (before the plant saturates it) and `target` a `quadfail_core.target.Target`. Like the
paper ("the difference between the desired target state and the attained state after the time
step"), the rewards here score `next_state`; `state` and `action` are there for rewards that want
them (effort, rate of change). `REWARDS` selects one by name (scenario files, the Gymnasium env).

The paper gives the form of its rewards but not their weights, which it tuned by hand; the weights
below are ours, each a field of a frozen dataclass so that a variant is `replace(reward, ...)`.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from quadfail_core.errors import UserError
from quadfail_core.state import N_STATES, PHI, THETA, ZN, P, Q, R, U, V, W, altitude
from quadfail_core.target import Target

Reward = Callable[[np.ndarray, np.ndarray, np.ndarray, Target], np.ndarray]


class UnknownRewardError(UserError, KeyError):
    """No reward of that name."""

    def __str__(self) -> str:  # KeyError would quote the message
        return str(self.args[0])


def _states(next_state) -> np.ndarray:
    return np.asarray(next_state, dtype=np.float64).reshape(-1, N_STATES)


@dataclass(frozen=True)
class AltitudeRateReward:
    """The paper's eq. 12, Reward = f[z_target - z, P_target - P, Q_target - Q, R_target - R], with
    f a weighted negative sum of absolute errors and rate targets of zero:

        r = -(w_z |z_target - z| + w_p |P| + w_q |Q| + w_r |R|),   z = altitude = -Zn.

    Our weights [per m, per rad/s]: 1 m of altitude error costs as much as 10 rad/s of roll or pitch
    rate or 100 rad/s of yaw rate. The task is altitude; P and Q are penalized to keep the vehicle
    from tumbling; R only lightly, because with a rotor lost the vehicle must spin (the relaxed hover
    of Mueller and D'Andrea) and a heavy yaw term makes the altitude unattainable, which is what the
    paper found before it switched rewards (eq. 13-14, `SwitchedReward`).
    """

    altitude_weight: float = 1.0
    roll_rate_weight: float = 0.1
    pitch_rate_weight: float = 0.1
    yaw_rate_weight: float = 0.01

    def __call__(self, state, action, next_state, target: Target) -> np.ndarray:
        s = _states(next_state)
        return -(self.altitude_weight * np.abs(target.altitude_m - altitude(s[:, ZN]))
                 + self.roll_rate_weight * np.abs(s[:, P])
                 + self.pitch_rate_weight * np.abs(s[:, Q])
                 + self.yaw_rate_weight * np.abs(s[:, R]))


@dataclass(frozen=True)
class SwitchedReward:
    """The paper's reward switching, eq. 13-14: while the yaw rate is acceptable the agent is scored
    on altitude, once it is not, on yaw rate alone (so it may trade height for stopping the spin):

        |R| <  threshold:   r = -w_z |z_target - z|      (eq. 13)
        |R| >= threshold:   r = -w_r |R_target - R|      (eq. 14, R_target = 0)

    The paper's threshold is 10 rad/s. With both weights 1 the yaw branch scores at most -10, worse
    than the altitude branch until the altitude error reaches 10 m, so near the target the agent is
    pushed back under the threshold. The reward jumps at the threshold, as the paper's does.
    """

    yaw_rate_threshold_radps: float = 10.0
    altitude_weight: float = 1.0
    yaw_rate_weight: float = 1.0

    def __call__(self, state, action, next_state, target: Target) -> np.ndarray:
        s = _states(next_state)
        yaw_rate = np.abs(s[:, R])
        return np.where(yaw_rate < self.yaw_rate_threshold_radps,
                        -self.altitude_weight * np.abs(target.altitude_m - altitude(s[:, ZN])),
                        -self.yaw_rate_weight * yaw_rate)


@dataclass(frozen=True)
class HoverReward:
    """Dense reward for the spinning three-rotor hover, on the true next state (never positive):

        r = -(w_alt |dz| + w_climb |climb| + w_tilt_rate |w_perp| + w_drift |v_h| + w_tilt tilt)
                                                    (each of the first four capped at `cap`)

    dz altitude error [m], climb vertical speed [m/s], w_perp the part of the body rate that moves the
    world 'up' direction in the body (w - (w . n) n: zero in any steady spin, relaxed hovers included,
    so the spin itself is free), v_h horizontal speed [m/s], tilt the angle [rad] of the thrust axis
    (body -z) from the vertical: it prefers the upright spin (the opposite rotor idle, which is this
    vehicle's static three-rotor balance) to a tilted relaxed hover, and penalises at once what a
    moment would do a second later. A crash is the env's terminal_reward. DDPG trains on it
    (`reward: hover` in config/ddpg/default.yaml, weights from `reward_params`); it is not in REWARDS.
    """

    altitude_weight: float = 0.2
    climb_weight: float = 0.1
    tilt_rate_weight: float = 0.05
    drift_weight: float = 0.01
    tilt_weight: float = 0.0
    cap: float = 10.0

    @property
    def worst(self) -> float:
        """The lowest reward of one step."""
        return -(self.cap * (self.altitude_weight + self.climb_weight + self.tilt_rate_weight + self.drift_weight)
                 + math.pi * self.tilt_weight)

    def __call__(self, state, action, next_state, target: Target) -> np.ndarray:
        s = _states(next_state)
        sth, cth = np.sin(s[:, THETA]), np.cos(s[:, THETA])
        sph, cph = np.sin(s[:, PHI]), np.cos(s[:, PHI])
        n = np.stack([sth, -sph * cth, -cph * cth], axis=1)
        v, w = s[:, [U, V, W]], s[:, [P, Q, R]]
        climb = np.sum(n * v, axis=1)
        w_perp = np.linalg.norm(w - np.sum(w * n, axis=1, keepdims=True) * n, axis=1)
        v_h = np.linalg.norm(v - climb[:, None] * n, axis=1)
        dz = -s[:, ZN] - target.altitude_m
        tilt = np.arccos(np.clip(-n[:, 2], -1.0, 1.0))  # angle of body -z (the thrust axis) from world up
        c = self.cap
        return -(self.altitude_weight * np.minimum(np.abs(dz), c) + self.climb_weight * np.minimum(np.abs(climb), c)
                 + self.tilt_rate_weight * np.minimum(w_perp, c) + self.drift_weight * np.minimum(v_h, c)
                 + self.tilt_weight * tilt)


altitude_rate_reward = AltitudeRateReward()
switched_reward = SwitchedReward()

REWARDS: dict[str, Reward] = {
    "altitude_rate": altitude_rate_reward,
    "switched": switched_reward,
}


def get_reward(reward: str | Reward) -> Reward:
    """A reward by name (a key of REWARDS) or the callable itself."""
    if callable(reward):
        return reward
    if reward not in REWARDS:
        raise UnknownRewardError(f"unknown reward {reward!r}; available: {', '.join(sorted(REWARDS))}")
    return REWARDS[reward]
