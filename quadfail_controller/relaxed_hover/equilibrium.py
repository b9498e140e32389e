"""The relaxed-hover equilibrium of a quadrocopter with one rotor lost (Mueller & D'Andrea [MD14]).

Definition [MD14, relaxed hover]: a relaxed hover is a motion in which the vehicle stays substantially in
one place and everything is constant in the body frame: body rates w_bar, rotor thrusts f_bar and the
direction n_bar, a body-fixed unit vector that points up in the world. Constant rates and a
world-fixed n_bar force w_bar || n_bar (the vehicle spins about its "primary axis" n_bar at
|w_bar| rad/s), and staying in place forces the thrust, averaged over a revolution, to carry the
weight along n_bar [MD14, relaxed hover]. In our body FRD axes thrust acts along -z_body, so with
n_bar = (n_x, n_y, n_z), n_z < 0,

  (R1)  0 = M(w_bar, s_bar) - w_bar x J w_bar            moment balance (J w' = 0), model.py
  (R2)  0 = n_bar . F(w_bar, s_bar) - m g,  n_bar = -sign(w_z) w_bar / |w_bar|  (pointing up)

The thrust's component across n_bar does not average out for free: it turns the centre of mass on a
small circle at the spin rate, at a body velocity v_bar that is constant in the body frame too,

  (R3)  w_bar x v_bar = F(w_bar, s_bar, v_bar) / m - g n_bar,   v_bar . n_bar = 0

(the body-frame translational equation with v' = 0; gravity in the body is -g n_bar). For the
hummingbird at rho = 0.5 the circle has a 2 cm radius and v_bar is 0.25 m/s: small, but it enters the
hub velocities, so it is solved for (by fixed-point iteration inside each residual evaluation).

With three live rotors (R1)-(R2) are 4 equations in 3 rates + 3 thrusts: a 2-parameter family
[MD14, relaxed hover, single propeller loss]. As the paper does for a single failure, we fix the
family by symmetry and one ratio: the two rotors beside the lost one carry equal static thrust
s_a = s_b, and the rotor opposite the lost one carries s_o = rho s_a. rho is the one design choice
of the equilibrium (`RelaxedHoverDesign`): at rho = 0 the opposite rotor idles and can only push, so
one direction of roll/pitch moment is there only through the spin's coupling; a larger rho gives it
room both ways, slows the spin (its drag torque cancels part of the neighbours') and tilts n_bar
further off the body axis (19 deg at rho = 0.5, 38 deg at 0.8 for the hummingbird).

The opposite rotor has the same spin direction as the lost one, so the two remaining neighbours' drag
torques add and the body spins (the yaw equation of (R1)): for the hummingbird at rho = 0.5 at
|w_bar| = 13.1 rad/s (r = -12.4 rad/s with rotor 4 lost), balanced by the body yaw drag D_z r|r| (a third) and
the live rotors' in-plane drag (two thirds).

Solved by Newton's method on (w_bar, s_a) with a finite-difference Jacobian, from the pure-yaw guess.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from quadfail_controller.relaxed_hover.model import RotationalModel
from quadfail_core.errors import UserError


class EquilibriumError(UserError, RuntimeError):
    """No relaxed hover within the rotors' limits (e.g. the vehicle is too heavy for three rotors)."""


@dataclass(frozen=True)
class RotorRoles:
    """0-based rotor indices: the lost one, the one opposite it, the two beside it."""

    failed: int
    opposite: int
    beside: tuple[int, int]

    @property
    def live(self) -> np.ndarray:
        live = np.ones(4)
        live[self.failed] = 0.0
        return live


def rotor_roles(positions: np.ndarray, failed_rotor: int) -> RotorRoles:
    """Roles for a lost rotor (1-based): opposite = the rotor nearest the failed one mirrored through the centre."""
    k = failed_rotor - 1
    xy = positions[:, :2]
    opposite = int(np.argmin(np.linalg.norm(xy + xy[k], axis=1)))
    if opposite == k:
        raise ValueError(f"rotor {failed_rotor} has no opposite rotor in this layout")
    a, b = (i for i in range(4) if i not in (k, opposite))
    return RotorRoles(k, opposite, (a, b))


@dataclass(frozen=True)
class Equilibrium:
    failed_rotor: int  # 1-based
    roles: RotorRoles
    opposite_ratio: float  # rho = s_o / s_a
    omega: np.ndarray  # (3,) w_bar, body FRD [rad/s]
    primary_axis: np.ndarray  # (3,) n_bar, unit, body FRD, points up in the world (n_z < 0)
    velocity: np.ndarray  # (3,) v_bar, body FRD [m/s], (R3)
    static_thrust: np.ndarray  # (4,) s_bar [N], 0 at the lost rotor
    rotor_speed: np.ndarray  # (4,) Omega_bar [rad/s]
    residual: np.ndarray  # (4,) (R1) as J w' [N m] and (R2) [N] at the solution

    @property
    def spin_rate(self) -> float:
        """Signed rate about n_bar [rad/s]: w_bar = spin_rate * n_bar."""
        return float(self.omega @ self.primary_axis)

    @property
    def total_static_thrust(self) -> float:
        return float(self.static_thrust.sum())

    @property
    def tilt_rad(self) -> float:
        """Angle between n_bar and the thrust axis -z_body."""
        return float(np.arccos(np.clip(-self.primary_axis[2], -1.0, 1.0)))


def primary_axis_of(omega: np.ndarray) -> np.ndarray:
    """The unit vector along omega that points to the thrust side (n_z < 0)."""
    norm = float(np.linalg.norm(omega))
    if norm == 0.0:
        return np.array([0.0, 0.0, -1.0])
    n = omega / norm
    return -n if n[2] > 0.0 else n


def circling_velocity(model: RotationalModel, live: np.ndarray, omega: np.ndarray, static_thrust: np.ndarray,
                      tol: float = 1e-14, max_iter: int = 50) -> np.ndarray:
    """v_bar of (R3): the body velocity at which the thrust across n_bar is the centripetal force."""
    spin2 = float(omega @ omega)
    velocity = np.zeros(3)
    if spin2 == 0.0:
        return velocity
    n = primary_axis_of(omega)
    for _ in range(max_iter):
        force, _ = model.wrench(omega, static_thrust, live, velocity)
        accel = force / model.mass_kg - model.gravity_mps2 * n
        accel -= (accel @ omega) * omega / spin2  # the part across w_bar; along it is (R2)
        new = -np.cross(omega, accel) / spin2  # w x v = a for v perpendicular to w
        if np.max(np.abs(new - velocity)) < tol:
            return new
        velocity = new
    return velocity


def balance(model: RotationalModel, live: np.ndarray, omega: np.ndarray, static_thrust: np.ndarray) -> np.ndarray:
    """(R1) as J w' (3,) and (R2) (1,) at the circling velocity of (R3): all zero at a relaxed hover."""
    velocity = circling_velocity(model, live, omega, static_thrust)
    force, moment = model.wrench(omega, static_thrust, live, velocity)
    euler = moment - np.cross(omega, model.inertia @ omega)
    return np.append(euler, primary_axis_of(omega) @ force - model.weight_n)


def solve_equilibrium(model: RotationalModel, failed_rotor: int, opposite_ratio: float,
                      speed_max_radps: float | None = None, tol: float = 1e-12, max_iter: int = 100) -> Equilibrium:
    """The relaxed hover with `failed_rotor` (1-based) lost and s_o = opposite_ratio * s_a."""
    if not 0.0 <= opposite_ratio <= 1.0:
        raise ValueError(f"opposite_ratio must lie in [0, 1], got {opposite_ratio}")
    roles = rotor_roles(model.positions, failed_rotor)
    live = roles.live
    shape = np.zeros(4)
    shape[list(roles.beside)] = 1.0
    shape[roles.opposite] = opposite_ratio

    def unknowns_to(z):
        return z[:3], z[3] * shape

    def residual(z):
        omega, s = unknowns_to(z)
        return balance(model, live, omega, s)

    # Guess: thrust along the body axis carries the weight; the spin balances the yaw drag torque.
    s_a = model.weight_n / shape.sum()
    yaw_torque = -np.sum(model.spins * model.moment_constant * s_a * shape)
    drag = max(model.body_drag[2], 1e-6)
    z = np.array([0.0, 0.0, np.sign(yaw_torque) * np.sqrt(abs(yaw_torque) / drag), s_a])
    size = len(z)
    scale = np.array([1.0, 1.0, 1.0, 1.0 / model.mass_kg])  # moments ~0.1 N m, force ~ m g
    f = residual(z) * scale
    for _ in range(max_iter):
        if np.max(np.abs(f)) < tol:
            break
        jac = np.empty((size, size))
        for j in range(size):
            dz = np.zeros(size)
            dz[j] = 1e-7 * max(1.0, abs(z[j]))
            jac[:, j] = (residual(z + dz) * scale - residual(z - dz) * scale) / (2.0 * dz[j])
        step = np.linalg.solve(jac, -f)
        t = 1.0  # backtracking keeps Newton on the branch it started from
        while t > 1e-4:
            trial = residual(z + t * step) * scale
            if np.max(np.abs(trial)) < np.max(np.abs(f)):
                break
            t *= 0.5
        z, f = z + t * step, residual(z + t * step) * scale
    omega, s = unknowns_to(z)
    res = balance(model, live, omega, s)
    if not np.max(np.abs(res)) < 1e-8 or s.min() < 0.0:
        raise EquilibriumError(f"no relaxed hover found for rotor {failed_rotor} lost at rho={opposite_ratio} "
                               f"(residual {np.max(np.abs(res)):.2e})")
    speed = model.rotor_speed(s) * live
    if speed_max_radps is not None and speed.max() > speed_max_radps:
        raise EquilibriumError(f"the relaxed hover with rotor {failed_rotor} lost at rho={opposite_ratio} needs "
                               f"{speed.max():.0f} rad/s, above the motors' {speed_max_radps:.0f} rad/s")
    velocity = circling_velocity(model, live, omega, s)
    return Equilibrium(failed_rotor, roles, float(opposite_ratio), omega, primary_axis_of(omega), velocity, s,
                       speed, res)
