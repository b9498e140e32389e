"""Linearised reduced-attitude dynamics about the relaxed hover, and the LQR that stabilises them.

Reduced attitude [MD14, control: reduced attitude]. What holds the vehicle up is where the primary
axis points, not its heading, so the attitude is reduced to n = C_body->NED^T n_w, the desired
primary-axis direction n_w (a world unit vector, from the outer loop) seen in the body frame. n_w is
fixed in the world, so
    n' = -w x n,
i.e. n_x' = r n_y - q n_z, n_y' = p n_z - r n_x, with n_z = -sqrt(1 - n_x^2 - n_y^2) (up). Together
with J w' = M - w x J w (model.py, at the equilibrium's circling velocity v_bar, held) the state is
    x = (p, q, r, n_x, n_y)
and the relaxed hover of equilibrium.py is its equilibrium x_bar = (w_bar, n_bar_x, n_bar_y).
The paper's state is (p, q, n_x, n_y), the yaw rate left to itself; we keep r in the model (it is
stable on its own, by the yaw drag, and carries no weight), so that the gain knows how a spin error
couples into roll and pitch.

Inputs. The outer loop sets the collective (all static thrusts scaled by one factor, which keeps the
ratio rho); the attitude law moves thrust between the three live rotors without changing the sum:
    s = s_bar * collective + E u,   E = [(e_a - e_b)/sqrt 2, (2 e_o - e_a - e_b)/sqrt 6]  (4 x 2)
(u1: differential of the two rotors beside the lost one, u2: from them to the opposite rotor).

Linearisation x~' = A x~ + B u about (x_bar, u = 0) by central differences of the model
[MD14, control: linearisation], and the LQR [MD14, control: LQR]: u = -K (x - x_bar), K from the
continuous Riccati equation (lqr.py) with Bryson-rule weights (`RelaxedHoverDesign`). The open loop
is not asymptotically stable (the axis precesses, undamped, at the spin rate: eigenvalues +-13.3j for
the hummingbird); the closed loop's slowest mode is the yaw rate's own (-1.1 /s). The check
`discrete_closed_loop` closes the loop as it runs on the plant: zero-order hold at the control
period, first-order motor lag (the slower, spin-down time constant) between command and thrust.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from quadfail_controller.relaxed_hover.equilibrium import Equilibrium, solve_equilibrium
from quadfail_controller.relaxed_hover.lqr import lqr_gain, zero_order_hold
from quadfail_controller.relaxed_hover.model import RotationalModel
from quadfail_core.vehicle import Vehicle

N_ATT = 5  # p, q, r, n_x, n_y
N_INPUT = 2


@dataclass(frozen=True)
class RelaxedHoverDesign:
    """Design weights; the only numbers not read from the vehicle file. Bryson's rule: each weight is
    1 / (acceptable deviation)^2, so they are written as those deviations.

    opposite_ratio: rho = s_o / s_a of the equilibrium. 0.5 keeps the opposite rotor mid-range (it can
      push and give) and the spin moderate; the primary axis then sits 19 deg off the body axis for
      the hummingbird. See equilibrium.py.
    """

    opposite_ratio: float = 0.5
    rate_deviation_radps: float = 2.0  # p, q
    spin_deviation_radps: float = 0.0  # r: 0 = no weight (r is stable by itself)
    axis_deviation: float = 0.1  # n_x, n_y (about 6 deg)
    input_deviation_n: float = 1.8  # differential static thrust [N]
    # Outer loop: natural frequency [rad/s] and damping per axis; integral [1/s^3] on altitude.
    position_omega: float = 0.9
    position_zeta: float = 0.9
    altitude_omega: float = 1.5
    altitude_zeta: float = 0.9
    altitude_integral: float = 0.3
    max_axis_tilt_rad: float = 0.35  # how far the outer loop may tilt n_w from vertical
    max_axis_error: float = 0.2  # |(n_x, n_y) - set point| the inner loop acts on, at most (policy.py)
    integral_limit_mps2: float = 3.0  # anti-windup: |Ki * integral| <= this


DEFAULT_DESIGN = RelaxedHoverDesign()


@dataclass(frozen=True)
class AttitudeDesign:
    """Everything the in-flight law needs for one lost rotor."""

    equilibrium: Equilibrium
    state_bar: np.ndarray  # (5,) x_bar
    input_basis: np.ndarray  # (4, 2) E
    a: np.ndarray  # (5, 5)
    b: np.ndarray  # (5, 2)
    gain: np.ndarray  # (2, 5) K

    @property
    def closed_loop_eigenvalues(self) -> np.ndarray:
        return np.linalg.eigvals(self.a - self.b @ self.gain)


def input_basis(eq: Equilibrium) -> np.ndarray:
    a, b = eq.roles.beside
    o = eq.roles.opposite
    e = np.zeros((4, N_INPUT))
    e[a, 0], e[b, 0] = 1.0 / np.sqrt(2.0), -1.0 / np.sqrt(2.0)
    e[o, 1], e[a, 1], e[b, 1] = 2.0 / np.sqrt(6.0), -1.0 / np.sqrt(6.0), -1.0 / np.sqrt(6.0)
    return e


def reduced_dynamics(model: RotationalModel, eq: Equilibrium, basis: np.ndarray, x: np.ndarray,
                     u: np.ndarray) -> np.ndarray:
    """x' of the reduced attitude x = (p, q, r, n_x, n_y) at thrust-neutral input u."""
    omega = x[:3]
    n = np.array([x[3], x[4], -np.sqrt(max(1.0 - x[3] ** 2 - x[4] ** 2, 0.0))])
    omega_dot = model.angular_acceleration(omega, eq.static_thrust + basis @ u, eq.roles.live, eq.velocity)
    n_dot = -np.cross(omega, n)
    return np.concatenate([omega_dot, n_dot[:2]])


def linearise(model: RotationalModel, eq: Equilibrium, basis: np.ndarray, step: float = 1e-6):
    """(A, B) by central differences about (x_bar, 0)."""
    x_bar = np.concatenate([eq.omega, eq.primary_axis[:2]])
    u0 = np.zeros(N_INPUT)
    a = np.empty((N_ATT, N_ATT))
    b = np.empty((N_ATT, N_INPUT))
    for j in range(N_ATT):
        d = np.zeros(N_ATT)
        d[j] = step
        a[:, j] = (reduced_dynamics(model, eq, basis, x_bar + d, u0)
                   - reduced_dynamics(model, eq, basis, x_bar - d, u0)) / (2.0 * step)
    for j in range(N_INPUT):
        d = np.zeros(N_INPUT)
        d[j] = step
        b[:, j] = (reduced_dynamics(model, eq, basis, x_bar, d)
                   - reduced_dynamics(model, eq, basis, x_bar, -d)) / (2.0 * step)
    return x_bar, a, b


def weights(design: RelaxedHoverDesign) -> tuple[np.ndarray, np.ndarray]:
    rate = 1.0 / design.rate_deviation_radps**2
    spin = 1.0 / design.spin_deviation_radps**2 if design.spin_deviation_radps > 0.0 else 0.0
    axis = 1.0 / design.axis_deviation**2
    q = np.diag([rate, rate, spin, axis, axis])
    r = np.eye(N_INPUT) / design.input_deviation_n**2
    return q, r


def design_attitude(vehicle: Vehicle, failed_rotor: int, design: RelaxedHoverDesign = RelaxedHoverDesign(),
                    model: RotationalModel | None = None) -> AttitudeDesign:
    """Equilibrium, linearisation and LQR gain for the loss of `failed_rotor` (1-based)."""
    model = model or RotationalModel.from_vehicle(vehicle)
    eq = solve_equilibrium(model, failed_rotor, design.opposite_ratio, vehicle.rotor_speed_max_radps)
    basis = input_basis(eq)
    x_bar, a, b = linearise(model, eq, basis)
    q, r = weights(design)
    return AttitudeDesign(eq, x_bar, basis, a, b, lqr_gain(a, b, q, r))


def discrete_closed_loop(att: AttitudeDesign, period_s: float, motor_time_constant_s: float) -> np.ndarray:
    """Eigenvalues (z-plane) of the loop as flown: u held per period, thrust lagging the command.

    Augmented state (x~, u_actual): u_actual' = (u_cmd - u_actual) / tau, x~' = A x~ + B u_actual,
    u_cmd = -K x~ sampled each period. Stable iff every |z| < 1.
    """
    n, m = att.b.shape
    tau = motor_time_constant_s
    a_aug = np.zeros((n + m, n + m))
    a_aug[:n, :n], a_aug[:n, n:] = att.a, att.b
    a_aug[n:, n:] = -np.eye(m) / tau
    b_aug = np.zeros((n + m, m))
    b_aug[n:, :] = np.eye(m) / tau
    ad, bd = zero_order_hold(a_aug, b_aug, period_s)
    k_aug = np.hstack([att.gain, np.zeros((m, m))])
    return np.linalg.eigvals(ad - bd @ k_aug)
