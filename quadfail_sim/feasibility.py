"""Can this vehicle hover on three rotors? Margins computed from the vehicle file alone.

With rotor k gone, static balance (no spin about a tilted axis) needs the rotor opposite k at zero
thrust, since it is the only one whose roll and pitch moments no other rotor cancels; the other two
carry the weight and their drag torques add, so the vehicle spins up until body yaw drag balances
them. `static_margin` = (thrust of those two at full speed) / weight.

Mueller and D'Andrea's relaxed hover (ICRA 2014) does better: the body spins at a steady rate w about
a primary axis tilted from z_body, and the gyroscopic term w x J w carries a roll/pitch moment from
the opposite rotor, so that rotor can help lift. For Jx = Jy = J and rotors 'a', 'b' at equal thrust F
beside the opposite rotor 'o' at F_o, the steady state (gyroscopic effect of the rotors neglected) is
    L = q r (Jz - J),  M = p r (J - Jz),  N_rotors(F, F_o) = k_r r |r|,
with the primary axis tilted by alpha, tan(alpha) = sqrt(p^2 + q^2) / |r|, and a vertical lift of
(2F + F_o) cos(alpha). `relaxed_margin` is the best such lift over the thrust range, divided by the
weight; above 1 a relaxed hover exists in the model.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from quadfail_core.vehicle import Vehicle


@dataclass(frozen=True)
class ThreeRotorMargins:
    failed_rotor: int  # 1..4
    opposite_rotor: int
    static_margin: float  # two rotors at full thrust / weight
    all_three_margin: float  # three rotors at full thrust / weight (an upper bound)
    relaxed_margin: float  # best relaxed-hover lift / weight
    relaxed_spin_radps: float  # yaw rate of that relaxed hover
    relaxed_opposite_thrust_fraction: float  # F_o / F_max at the best relaxed hover

    @property
    def feasible(self) -> bool:
        return max(self.static_margin, self.relaxed_margin) >= 1.0

    def describe(self, vehicle: Vehicle) -> str:
        head = f"{vehicle.name} without rotor {self.failed_rotor}:"
        if self.static_margin >= 1.0:
            return (f"{head} static three-rotor hover holds with margin {self.static_margin:.2f} "
                    f"(rotors beside it carry the weight, rotor {self.opposite_rotor} idle)")
        if self.relaxed_margin >= 1.0:
            return (f"{head} static balance carries only {self.static_margin:.2f} of the weight; a relaxed hover "
                    f"spinning at {abs(self.relaxed_spin_radps):.0f} rad/s with rotor {self.opposite_rotor} at "
                    f"{self.relaxed_opposite_thrust_fraction:.0%} thrust reaches {self.relaxed_margin:.2f}: thin")
        return (f"{head} cannot hover: static balance carries {self.static_margin:.2f} and the best relaxed hover "
                f"{self.relaxed_margin:.2f} of the weight; it can only descend")


def three_rotor_margins(vehicle: Vehicle, failed_rotor: int, grid: int = 401) -> ThreeRotorMargins:
    pos = vehicle.rotor_position_m
    k = failed_rotor - 1
    opposite = int(np.argmin(np.linalg.norm(pos[:, :2] + pos[k, :2], axis=1)))
    beside = [i for i in range(4) if i not in (k, opposite)]
    weight, f_max = vehicle.weight_n, vehicle.max_rotor_thrust_n
    static = 2.0 * f_max / weight

    f = np.linspace(0.0, f_max, grid)[:, None]  # thrust of each rotor beside the failed one
    f_o = np.linspace(0.0, f_max, grid)[None, :]  # thrust of the opposite rotor
    x, y = pos[:, 0], pos[:, 1]
    c, spin = vehicle.moment_constant_m, vehicle.rotor_spin
    roll = -(y[beside[0]] + y[beside[1]]) * f - y[opposite] * f_o
    pitch = (x[beside[0]] + x[beside[1]]) * f + x[opposite] * f_o
    yaw = -c * (spin[beside[0]] + spin[beside[1]]) * f - c * spin[opposite] * f_o
    k_r = vehicle.angular_drag_nms2[2]
    j, jz = 0.5 * (vehicle.inertia_xx + vehicle.inertia_yy), vehicle.inertia_zz
    with np.errstate(divide="ignore", invalid="ignore"):
        r = np.sign(yaw) * np.sqrt(np.abs(yaw) / k_r) if k_r > 0 else np.full_like(yaw, np.inf)
        p_rate = pitch / (r * (j - jz))
        q_rate = roll / (r * (jz - j))
        tilt = np.arctan2(np.hypot(p_rate, q_rate), np.abs(r))
    lift = np.where(np.isfinite(tilt), (2.0 * f + f_o) * np.cos(tilt), 0.0)
    lift = np.where(np.isfinite(tilt), lift, 0.0)
    best = np.unravel_index(np.argmax(lift), lift.shape)
    return ThreeRotorMargins(
        failed_rotor=failed_rotor, opposite_rotor=opposite + 1, static_margin=static,
        all_three_margin=3.0 * f_max / weight, relaxed_margin=float(lift[best] / weight),
        relaxed_spin_radps=float(r[best]), relaxed_opposite_thrust_fraction=float(f_o[0, best[1]] / f_max),
    )
