"""`dp-paper`: the paper's own DP controller, for comparison with the table controller `dp`.

The paper (Sec. III.C, Fig. 3): "at each step all actions were evaluated using a given reward
function. The action vector resulting in maximum reward values of the states was then stored to make
a complete episodic action sequence", with the switched reward (eq. 13-14): altitude error while the
yaw rate is under 10 rad/s, the yaw rate above it. So, each control period and for each vehicle:
every action of a discretised set (each of the three healthy rotors at one of `levels` speeds from
stop to full, levels^3 actions) is flown one control period through the model (the plant itself,
`BatchSimulator`, from the measured state, with the fault known), scored by
`quadfail_controller.reward.SwitchedReward` on the state it reaches, and the best is commanded.
This is a greedy one-step search in flight: a simulation of every action in every period, which the
table controller exists to avoid.

The controller does not measure rotor speeds; it carries the model's rotor speeds after the chosen
action as its estimate for the next period (exact where the model is). Vehicles with four healthy
rotors are flown by `baseline`, as the paper's: without the spin-up of weakened rotors, and where the
scenario does not tell the rotor health no rotor is taken as lost. Which rotor is lost: the rule of
`fault_tolerant.py` (`lost_rotors`).
"""

from __future__ import annotations

import itertools

import numpy as np

from quadfail_controller.base import Controller, Observation
from quadfail_controller.baseline import BaselineController
from quadfail_controller.fault_tolerant import lost_rotors
from quadfail_controller.reward import SwitchedReward
from quadfail_core.target import Target
from quadfail_core.vehicle import Vehicle
from quadfail_sim.simulator import BatchSimulator


class PaperDPController(Controller):
    name = "dp-paper"

    def __init__(self, vehicle: Vehicle, target: Target, levels: int = 9, reward=None, horizon_periods: int = 1):
        super().__init__(vehicle, target)
        if levels < 2 or horizon_periods < 1:
            raise ValueError("need at least 2 speed levels and a horizon of at least 1 period")
        self.levels = np.linspace(vehicle.rotor_speed_min_radps, vehicle.rotor_speed_max_radps, levels)
        self.combos = np.array(list(itertools.product(self.levels, repeat=3)))  # (A, 3)
        self.reward = reward or SwitchedReward()
        self.horizon = horizon_periods
        self.baseline = BaselineController(vehicle, target)
        self.reset(1)

    def reset(self, n: int) -> None:
        self.baseline.reset(n)
        self.rotor_estimate = np.full((n, 4), self.vehicle.hover_rotor_speed_radps)
        self._sim: BatchSimulator | None = None

    def set_target(self, target: Target) -> None:
        super().set_target(target)  # the reward reads self.target
        self.baseline.set_target(target)

    def _simulator(self, size: int) -> BatchSimulator:
        if self._sim is None or self._sim.n != size:
            self._sim = BatchSimulator(self.vehicle, size)
        return self._sim

    def act(self, obs: Observation, period_s: float) -> np.ndarray:
        states = np.asarray(obs.state, dtype=float)
        n = len(states)
        if self.rotor_estimate.shape[0] != n:
            self.reset(n)
        told = obs.rotor_health is not None
        health = np.asarray(obs.rotor_health, dtype=float).reshape(n, 4) if told else np.ones((n, 4))
        worst = lost_rotors(health)
        lost = worst >= 0
        out = self.baseline.act(obs, period_s) if not lost.all() else np.empty((n, 4))
        flying = np.flatnonzero(lost)
        if len(flying):
            a = len(self.combos)
            sim = self._simulator(len(flying) * a)
            per_vehicle = np.zeros((len(flying), a, 4))
            for j, k in enumerate(flying):
                live = [i for i in range(4) if i != worst[k]]
                per_vehicle[j][:, live] = self.combos
                per_vehicle[j][:, worst[k]] = self.vehicle.rotor_speed_min_radps
            cmd = per_vehicle.reshape(-1, 4)
            sim.reset(np.repeat(states[flying], a, axis=0), np.repeat(self.rotor_estimate[flying], a, axis=0))
            sim.set_effectiveness(np.repeat(health[flying], a, axis=0))
            sim.step(cmd, period_s)
            next_rotor_speed = sim.rotor_speed.copy()
            for _ in range(self.horizon - 1):
                sim.step(cmd, period_s)
            score = self.reward(None, cmd, sim.state, self.target).reshape(len(flying), a)
            score = np.where(sim.termination.reshape(len(flying), a) == 0, score, -np.inf)
            best = np.argmax(score, axis=1)
            chosen = np.arange(len(flying)) * a + best
            out[flying] = cmd[chosen]
            self.rotor_estimate[flying] = next_rotor_speed[chosen]
        healthy = np.flatnonzero(~lost)
        self.rotor_estimate[healthy] = np.clip(out[healthy], self.vehicle.rotor_speed_min_radps,
                                               self.vehicle.rotor_speed_max_radps)
        return out
