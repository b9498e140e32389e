"""The DDPG policy at flight time: its file format, safe loading, and the `ddpg` controller.

What the policy sees (rotation-invariant features). With a rotor gone the body spins at ~19 rad/s,
so heading and the body's azimuth carry no information a hover needs. The actor reads, in the body
frame of the canonical vehicle (below):
    n        world 'up' in body axes, C_body->NED^T (0, 0, -1) = (s theta, -s phi c theta, -c phi c theta)
    p q r    body rates
    climb    vertical speed, up positive (n . v_body)
    dz       altitude - target altitude
    vh       the horizontal part of the body velocity, in body axes (v - (n . v) n)
each normalised as clip((raw - offset) / scale, -clip, clip); offsets, scales and the clip travel in
the policy file and are checked against FEATURES here. Position hold, in flight only: the `ddpg`
controller hands the actor n = C^T d, the thrust direction its position loop wants
(`position_hold.py`), in place of the world up; the policy steers the thrust axis there as it was
trained to steer it to 'up', so it holds the target's x, y without retraining. Training, and the
controller with `hold=NO_HOLD`, see the world up.

Which rotor failed (symmetry). The policy is trained for one case only, rotor 4 lost ("canonical").
The X layout maps onto itself under a body-frame transform S (a rotation by 180 deg about z, or a
mirror x -> -x or y -> -y); a mirror also reverses each rotor's spin, so it swaps the two diagonals.
For each failed rotor k there is an S that maps the loss of rotor k onto the loss of rotor 4:
vectors map as S v, angular rates (pseudovectors) as det(S) S w, and physical rotor i plays canonical
rotor perm[i]. `symmetry_frames` finds S and perm from the vehicle file and refuses a vehicle that is
not symmetric (inertia, positions and spins must map onto themselves). The actor's three outputs are
the canonical rotors 1, 2, 3 (the two beside the failed one and the opposite one); the failed rotor
is commanded to the minimum speed.

Actor. An MLP, ReLU hidden layers, sigmoid output scaled to the rotor-speed range
[rotor_speed_min, rotor_speed_max]. At flight time it runs in a numba kernel (features, symmetry,
MLP, mixing) in float64: microseconds per vehicle, no torch in the control loop.

When no rotor has failed (health all >= FAILED_BELOW) the controller flies the nominal `baseline`
law: the policy is for the three-rotor case only. Without rotor health (a scenario that does not
tell the controller) it assumes the paper's case, rotor 4 lost.

Policy file (`models/ddpg/policy.pt`): a torch.save'd dict of plain types and tensors only,
    {"format": "quadfail.ddpg_policy", "format_version": 1, "metadata": <JSON string>,
     "tensors": {"layers.0.weight": Tensor, "layers.0.bias": Tensor, ...}}
read with torch.load(weights_only=True), which unpickles no code: a file carrying a pickled object
is refused without running it. The metadata holds the observation and action specs, normalisation,
architecture, vehicle (every parameter the dynamics reads), reward, seed, training figures and code
version, and a SHA-256 of the tensors; a sidecar `policy.json` (a readable copy of the metadata)
holds the SHA-256 of the .pt file itself. Every check that fails raises PolicyFileError naming the
file and what is wrong.
"""

from __future__ import annotations

import hashlib
import json
import math
import os
import warnings
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
from numba import njit, prange

from quadfail_controller.base import Controller, Observation
from quadfail_core.target import Target
from quadfail_controller.position_hold import TARGET_X, TARGET_Y, PositionHold
import quadfail_sim.simulator  # noqa: F401,E402  (picks numba's threading layer before our parallel kernel runs)
from quadfail_core.vehicle import Vehicle
from quadfail_core.state import N_ROTORS, N_STATES

FORMAT = "quadfail.ddpg_policy"
FORMAT_VERSION = 1
CANONICAL_FAILED_ROTOR = 4  # 1-based: the policy's frame, the paper's case
FAILED_BELOW = 0.5  # a rotor of lower health is treated as lost
ENV_POLICY = "QUADFAIL_DDPG_POLICY"  # overrides the shipped policy file
PARALLEL_FROM = 256  # from this many vehicles on, the kernel spreads them over threads

# name, offset, scale (the clip is one number for all, in the file)
FEATURES = (
    ("up_x", 0.0, 1.0), ("up_y", 0.0, 1.0), ("up_z", 0.0, 1.0),
    ("p", 0.0, 5.0), ("q", 0.0, 5.0), ("r", 0.0, 20.0),
    ("climb_mps", 0.0, 2.0), ("altitude_error_m", 0.0, 3.0),
    ("vh_x_mps", 0.0, 3.0), ("vh_y_mps", 0.0, 3.0), ("vh_z_mps", 0.0, 3.0),
)
FEATURE_NAMES = tuple(f[0] for f in FEATURES)
N_FEATURES = len(FEATURES)
FEATURE_CLIP = 3.0
FEATURE_VERSION = 1  # bump when the meaning of a feature changes
N_OUTPUTS = 3  # canonical rotors 1, 2, 3


class PolicyFileError(ValueError):
    """A policy file is unreadable, corrupt, or does not fit the spec or the vehicle."""


def shipped_policy_path() -> Path:
    from quadfail_core.paths import share_dir

    return share_dir() / "models" / "ddpg" / "policy.pt"


# ----------------------------------------------------------------------------------------------
# Symmetry
# ----------------------------------------------------------------------------------------------

@dataclass(frozen=True)
class RotorFrame:
    """How the loss of `failed_rotor` is seen in the canonical frame (rotor 4 lost)."""

    failed_rotor: int  # 1-based, physical
    diag: np.ndarray  # (3,) S = diag(diag)
    det: float
    perm: np.ndarray  # (4,) int: canonical rotor (0-based) played by physical rotor i


_CANDIDATES = ((1.0, 1.0, 1.0), (-1.0, -1.0, 1.0), (-1.0, 1.0, 1.0), (1.0, -1.0, 1.0))


def symmetry_frames(vehicle: Vehicle, tol: float = 1e-9) -> list[RotorFrame]:
    """The four frames (failed rotor 1..4); PolicyFileError if the vehicle lacks the symmetry."""
    pos, spin = np.asarray(vehicle.rotor_position_m, float), np.asarray(vehicle.rotor_spin, float)
    inertia = np.array([[vehicle.inertia_xx, 0.0, vehicle.inertia_xz], [0.0, vehicle.inertia_yy, 0.0],
                        [vehicle.inertia_xz, 0.0, vehicle.inertia_zz]])
    scale = max(float(np.abs(pos).max()), 1e-12)
    frames = []
    for k in range(N_ROTORS):
        found = None
        for d in _CANDIDATES:
            s = np.diag(d)
            det = float(np.prod(d))
            if not np.allclose(s @ inertia @ s.T, inertia, rtol=tol, atol=tol * np.abs(inertia).max()):
                continue
            mapped = pos @ s.T
            perm = []
            for i in range(N_ROTORS):
                hit = [j for j in range(N_ROTORS)
                       if np.allclose(mapped[i], pos[j], atol=tol * scale) and det * spin[i] == spin[j]]
                perm.append(hit[0] if len(hit) == 1 else -1)
            if -1 in perm or sorted(perm) != list(range(N_ROTORS)) or perm[k] != CANONICAL_FAILED_ROTOR - 1:
                continue
            found = RotorFrame(k + 1, np.array(d), det, np.array(perm, dtype=np.int64))
            break
        if found is None:
            raise PolicyFileError(f"vehicle {vehicle.name!r} has no body-frame symmetry that maps the loss of rotor "
                                  f"{k + 1} onto the loss of rotor {CANONICAL_FAILED_ROTOR}; the DDPG policy needs it")
        frames.append(found)
    return frames


# ----------------------------------------------------------------------------------------------
# Compiled kernels: features and the actor
# ----------------------------------------------------------------------------------------------

@njit(cache=True, error_model="numpy")
def _thrust_direction_in_body(s, hold):
    """C^T d, the position loop's desired thrust direction d (NED) in body axes; hold: `PositionHold.packed`.
    The same lines as `dp/kernels.thrust_direction_in_body` (numba caches per file; a test keeps them equal)."""
    phi, theta, psi = s[6], s[7], s[8]
    cph, sph, cth, sth = math.cos(phi), math.sin(phi), math.cos(theta), math.sin(theta)
    cps, sps = math.cos(psi), math.sin(psi)
    c00, c01, c02 = cth * cps, sph * sth * cps - cph * sps, cph * sth * cps + sph * sps  # C_body->NED, ZYX
    c10, c11, c12 = cth * sps, sph * sth * sps + cph * cps, cph * sth * sps - sph * cps
    c20, c21, c22 = -sth, sph * cth, cph * cth
    vx = c00 * s[0] + c01 * s[1] + c02 * s[2]  # world (NED) velocity
    vy = c10 * s[0] + c11 * s[1] + c12 * s[2]
    ax = hold[2] * (hold[0] - s[9]) - hold[3] * vx
    ay = hold[2] * (hold[1] - s[10]) - hold[3] * vy
    size = math.sqrt(ax * ax + ay * ay)
    if not math.isfinite(size):
        ax, ay, size = 0.0, 0.0, 0.0
    if size > hold[4]:  # limit the tilt, keeping the direction
        ax, ay = ax * hold[4] / size, ay * hold[4] / size
    g = hold[5]
    norm = math.sqrt(ax * ax + ay * ay + g * g)
    d0, d1, d2 = ax / norm, ay / norm, -g / norm
    return (c00 * d0 + c10 * d1 + c20 * d2, c01 * d0 + c11 * d1 + c21 * d2, c02 * d0 + c12 * d1 + c22 * d2)


@njit(cache=True, error_model="numpy")
def _features(s, target_alt, sd, det, offset, scale, clip, out, hold=None):
    """Normalised features (N_FEATURES,) of one measured state s (12,) seen through S = diag(sd).
    With `hold` (`PositionHold.packed`) the 'up' features are the position loop's thrust direction
    C^T d instead of the world up (`position_hold.py`); climb and vh stay on the true up."""
    phi, theta = s[6], s[7]
    cph, sph, cth, sth = math.cos(phi), math.sin(phi), math.cos(theta), math.sin(theta)
    nx, ny, nz = sth * sd[0], -sph * cth * sd[1], -cph * cth * sd[2]
    u, v, w = s[0] * sd[0], s[1] * sd[1], s[2] * sd[2]
    p, q, r = det * sd[0] * s[3], det * sd[1] * s[4], det * sd[2] * s[5]
    climb = nx * u + ny * v + nz * w
    if hold is None:
        out[0] = nx
        out[1] = ny
        out[2] = nz
    else:
        b0, b1, b2 = _thrust_direction_in_body(s, hold)
        out[0] = b0 * sd[0]
        out[1] = b1 * sd[1]
        out[2] = b2 * sd[2]
    out[3] = p
    out[4] = q
    out[5] = r
    out[6] = climb
    out[7] = -s[11] - target_alt
    out[8] = u - climb * nx
    out[9] = v - climb * ny
    out[10] = w - climb * nz
    for i in range(out.shape[0]):
        x = (out[i] - offset[i]) / scale[i]
        out[i] = min(max(x, -clip), clip)


@njit(cache=True, error_model="numpy", fastmath=True)
def _mlp(x, weights, sizes, work_a, work_b, out):
    """ReLU hidden layers, sigmoid output. weights: W0 (sizes[1], sizes[0]) row-major, b0, W1, b1, ..."""
    n_layers = sizes.shape[0] - 1
    src = work_a
    for i in range(sizes[0]):
        src[i] = x[i]
    at = 0
    for layer in range(n_layers):
        n_in, n_out = sizes[layer], sizes[layer + 1]
        dst = work_b if layer % 2 == 0 else work_a
        bias = at + n_in * n_out
        for j in range(n_out):
            acc = weights[bias + j]
            row = at + j * n_in
            for i in range(n_in):
                acc += weights[row + i] * src[i]
            if layer < n_layers - 1:
                dst[j] = acc if acc > 0.0 else 0.0
            else:
                dst[j] = 1.0 / (1.0 + math.exp(-acc))
        at = bias + n_out
        src = dst
    for j in range(sizes[n_layers]):
        out[j] = src[j]


@njit(cache=True, error_model="numpy")
def _policy_vehicle(state, f, target_alt, sdiag, dets, perms, offset, scale, clip, weights, sizes, speed_lo, speed_hi,
                    failed_cmd, feat, work_a, work_b, act, out, hold):
    _features(state, target_alt, sdiag[f], dets[f], offset, scale, clip, feat, hold)
    _mlp(feat, weights, sizes, work_a, work_b, act)
    for i in range(4):
        c = perms[f, i]
        out[i] = failed_cmd if c == 3 else speed_lo + (speed_hi - speed_lo) * act[c]


@njit(cache=True, error_model="numpy")
def _policy_batch(states, failed, target_alt, sdiag, dets, perms, offset, scale, clip, weights, sizes,
                  speed_lo, speed_hi, failed_cmd, out, hold=None):
    """Rotor commands out (N, 4) for the vehicles whose failed[k] >= 0 (0-based rotor); others untouched.
    hold: `PositionHold.packed`, or None for the policy alone (the world up in its features)."""
    width = sizes.max()
    feat, work_a, work_b, act = np.empty(sizes[0]), np.empty(width), np.empty(width), np.empty(sizes[-1])
    for k in range(states.shape[0]):
        if failed[k] >= 0:
            _policy_vehicle(states[k], failed[k], target_alt, sdiag, dets, perms, offset, scale, clip, weights, sizes,
                            speed_lo, speed_hi, failed_cmd, feat, work_a, work_b, act, out[k], hold)


@njit(cache=True, error_model="numpy", parallel=True)
def _policy_batch_parallel(states, failed, target_alt, sdiag, dets, perms, offset, scale, clip, weights, sizes,
                           speed_lo, speed_hi, failed_cmd, out, hold=None):
    """The same, vehicles spread over threads (each vehicle's numbers as in the serial kernel)."""
    n = states.shape[0]
    width = sizes.max()
    feat, work_a = np.empty((n, sizes[0])), np.empty((n, width))
    work_b, act = np.empty((n, width)), np.empty((n, sizes[-1]))
    for k in prange(n):
        if failed[k] >= 0:
            _policy_vehicle(states[k], failed[k], target_alt, sdiag, dets, perms, offset, scale, clip, weights, sizes,
                            speed_lo, speed_hi, failed_cmd, feat[k], work_a[k], work_b[k], act[k], out[k], hold)


@njit(cache=True)
def _features_batch(states, target_alt, sd, det, offset, scale, clip, out):
    """Features of N states all seen through one frame (training: canonical, S = I)."""
    for k in range(states.shape[0]):
        _features(states[k], target_alt, sd, det, offset, scale, clip, out[k])


@njit(cache=True)
def _failed_rotors(health, below, out):
    for k in range(health.shape[0]):
        worst, at = 2.0, -1
        for i in range(4):
            if health[k, i] < worst:
                worst, at = health[k, i], i
        out[k] = at if worst < below else -1


def feature_normalisation() -> tuple[np.ndarray, np.ndarray, float]:
    return (np.array([f[1] for f in FEATURES]), np.array([f[2] for f in FEATURES]), FEATURE_CLIP)


def canonical_features(states: np.ndarray, target_altitude_m: float) -> np.ndarray:
    """(N, N_FEATURES) normalised features of N measured states of the canonical vehicle (rotor 4 lost)."""
    states = np.ascontiguousarray(states, dtype=np.float64).reshape(-1, N_STATES)
    offset, scale, clip = feature_normalisation()
    out = np.empty((len(states), N_FEATURES))
    _features_batch(states, float(target_altitude_m), np.ones(3), 1.0, offset, scale, clip, out)
    return out


# ----------------------------------------------------------------------------------------------
# The vehicle a policy was trained for
# ----------------------------------------------------------------------------------------------

def vehicle_fingerprint(vehicle: Vehicle) -> dict[str, Any]:
    """Every vehicle parameter the dynamics reads, as JSON-able numbers."""
    b = vehicle.blade
    return {
        "name": vehicle.name, "mass_kg": vehicle.mass_kg, "gravity_mps2": vehicle.gravity_mps2,
        "inertia_kgm2": [vehicle.inertia_xx, vehicle.inertia_yy, vehicle.inertia_zz, vehicle.inertia_xz],
        "rotor_position_m": np.asarray(vehicle.rotor_position_m, float).round(12).tolist(),
        "rotor_spin": np.asarray(vehicle.rotor_spin, float).tolist(),
        "thrust_constant": vehicle.thrust_constant, "moment_constant_m": vehicle.moment_constant_m,
        "rotor_speed_range_radps": [vehicle.rotor_speed_min_radps, vehicle.rotor_speed_max_radps],
        "motor_time_constants_s": [vehicle.motor_time_constant_up_s, vehicle.motor_time_constant_down_s],
        "rotor_inertia_kgm2": vehicle.rotor_inertia_kgm2, "rotor_drag_coefficient": vehicle.rotor_drag_coefficient,
        "angular_drag_nms2": np.asarray(vehicle.angular_drag_nms2, float).tolist(),
        "blade": [b.radius_m, b.chord_m, float(b.blades), b.lift_slope_per_rad, b.twist_rad],
        "air_density_kgpm3": vehicle.air_density_kgpm3, "thrust_model": vehicle.thrust_model,
    }


def vehicle_mismatch(trained: dict[str, Any], vehicle: Vehicle, rtol: float = 1e-9) -> str | None:
    """None if `vehicle` is the one the policy was trained for, else what differs (name aside)."""
    now = vehicle_fingerprint(vehicle)
    if set(trained) != set(now):
        return f"the file's vehicle record has keys {sorted(trained)}, expected {sorted(now)}"
    for key in now:
        if key == "name":
            continue
        a, b = trained[key], now[key]
        if isinstance(b, str) or isinstance(a, str):
            if a != b:
                return f"{key} {b!r} (trained for {a!r})"
            continue
        try:
            a_arr, b_arr = np.asarray(a, dtype=float), np.asarray(b, dtype=float)
        except (TypeError, ValueError):
            return f"{key} in the file is not numeric: {a!r}"
        if a_arr.shape != b_arr.shape or not np.allclose(a_arr, b_arr, rtol=rtol, atol=0.0):
            return f"{key} {b} (trained for {a})"
    return None


# ----------------------------------------------------------------------------------------------
# The policy and its file
# ----------------------------------------------------------------------------------------------

@dataclass
class Policy:
    """An actor ready to fly: float64 weights, layer sizes and the metadata it came with."""

    layers: list[tuple[np.ndarray, np.ndarray]]  # [(W (out, in), b (out,)), ...]
    metadata: dict[str, Any]
    source: str = "<memory>"

    def __post_init__(self):
        self.sizes = np.array([self.layers[0][0].shape[1]] + [w.shape[0] for w, _ in self.layers], dtype=np.int64)
        self.flat = np.ascontiguousarray(np.concatenate([np.concatenate([w.ravel(), b.ravel()])
                                                         for w, b in self.layers]), dtype=np.float64)

    def forward(self, x: np.ndarray) -> np.ndarray:
        """(K, N_OUTPUTS) actor outputs in [0, 1] for K feature rows (numpy reference of the compiled kernel)."""
        for i, (w, b) in enumerate(self.layers):
            x = x @ w.T + b
            x = np.maximum(x, 0.0) if i < len(self.layers) - 1 else 1.0 / (1.0 + np.exp(-x))
        return x

    def check_vehicle(self, vehicle: Vehicle) -> None:
        trained = self.metadata["vehicle"]
        why = vehicle_mismatch(trained, vehicle)
        if why is not None:
            raise PolicyFileError(f"refusing policy {self.source}: it was trained for vehicle {trained.get('name')!r} and "
                                  f"this is {vehicle.name!r}, whose {why}")

    @property
    def control_period_s(self) -> float:
        return float(self.metadata["observation"]["control_period_s"])


def tensor_digest(tensors: dict[str, Any]) -> str:
    """SHA-256 over the tensors' names, dtypes, shapes and bytes, in name order."""
    h = hashlib.sha256()
    for name in sorted(tensors):
        t = tensors[name].detach().cpu().contiguous()
        h.update(f"{name}|{t.dtype}|{tuple(t.shape)}|".encode())
        h.update(t.numpy().tobytes())
    return h.hexdigest()


def file_sha256(path: Path) -> str:
    h = hashlib.sha256()
    with open(path, "rb") as f:
        for block in iter(lambda: f.read(1 << 20), b""):
            h.update(block)
    return h.hexdigest()


def layer_names(n_layers: int) -> list[tuple[str, str]]:
    return [(f"layers.{2 * i}.weight", f"layers.{2 * i}.bias") for i in range(n_layers)]


def spec_metadata(vehicle: Vehicle, control_period_s: float, hidden: list[int]) -> dict[str, Any]:
    """The parts of the metadata that the loader checks against the code and the vehicle."""
    offset, scale, clip = feature_normalisation()
    return {
        "observation": {
            "input": "12 measured states, paper order (U V W P Q R phi theta psi Xn Yn Zn), as decoded from the "
                     "wire, plus rotor health (4) to pick the symmetry frame",
            "features": list(FEATURE_NAMES), "feature_version": FEATURE_VERSION,
            "normalisation": {"offset": offset.tolist(), "scale": scale.tolist(), "clip": clip,
                              "rule": "clip((raw - offset) / scale, -clip, clip)"},
            "canonical_failed_rotor": CANONICAL_FAILED_ROTOR, "control_period_s": control_period_s,
        },
        "action": {
            "output": "4 rotor-speed commands [rad/s]", "actor_outputs": N_OUTPUTS,
            "actor_output_rotors": "canonical rotors 1, 2, 3; the failed rotor is commanded to the minimum speed",
            "squash": "sigmoid scaled to [rotor_speed_min, rotor_speed_max]",
            "range_radps": [vehicle.rotor_speed_min_radps, vehicle.rotor_speed_max_radps],
        },
        "architecture": {"sizes": [N_FEATURES, *hidden, N_OUTPUTS], "hidden_activation": "relu",
                         "output_activation": "sigmoid"},
        "vehicle": vehicle_fingerprint(vehicle),
    }


def save_policy(path: Path, tensors: dict[str, Any], metadata: dict[str, Any]) -> Path:
    """Write a policy file (and its sidecar policy.json with the file's SHA-256)."""
    import torch

    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    tensors = {k: v.detach().cpu().to(torch.float32).contiguous().clone() for k, v in tensors.items()}
    metadata = dict(metadata)
    metadata["format"], metadata["format_version"] = FORMAT, FORMAT_VERSION
    metadata["tensor_sha256"] = tensor_digest(tensors)
    tmp = path.with_suffix(path.suffix + ".tmp")
    torch.save({"format": FORMAT, "format_version": FORMAT_VERSION, "metadata": json.dumps(metadata, sort_keys=True),
                "tensors": tensors}, tmp)
    os.replace(tmp, path)
    sidecar = dict(metadata, file=path.name, file_sha256=file_sha256(path))
    path.with_suffix(".json").write_text(json.dumps(sidecar, indent=1, sort_keys=True) + "\n")
    return path


def _refuse(path, why: str) -> PolicyFileError:
    return PolicyFileError(f"refusing policy file {path}: {why}")


def _unpickler_reason(exc: Exception) -> str:
    text = " ".join(str(exc).split())
    key = "WeightsUnpickler error:"
    if key in text:
        reason = text.split(key, 1)[1].strip()
        for tail in (" Please use ", " Check the documentation"):
            reason = reason.split(tail)[0]
        return reason[:200] or "unsupported content"
    return text[:200]


def load_policy(path: Path | str, check_sidecar: bool = True) -> Policy:
    """Read and check a policy file. Refuses (PolicyFileError) anything that is not a policy this code
    can fly: unreadable or truncated, a pickle with objects in it, wrong format or version, a file whose
    bytes do not match its sidecar's or its tensors their digest, features or normalisation other than
    this code's, shapes that do not fit the architecture, non-finite weights."""
    import pickle

    import torch

    path = Path(path)
    if not path.is_file():
        raise _refuse(path, "no such file")
    sidecar_path = path.with_suffix(".json")
    if check_sidecar and sidecar_path.is_file():
        try:
            sidecar = json.loads(sidecar_path.read_text())
            expected = sidecar["file_sha256"]
        except (OSError, ValueError, KeyError, TypeError) as exc:
            raise _refuse(path, f"its sidecar {sidecar_path.name} is unreadable ({exc})") from None
        actual = file_sha256(path)
        if actual != expected:
            raise _refuse(path, f"SHA-256 {actual[:16]}... differs from {sidecar_path.name}'s {str(expected)[:16]}...: "
                                "the file is corrupt or was replaced")
    try:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")  # torch warns about pickle protocols before it refuses them
            blob = torch.load(path, map_location="cpu", weights_only=True)
    except pickle.UnpicklingError as exc:
        raise _refuse(path, "it is not a plain weights file: torch's weights-only unpickler refused it, and nothing "
                            f"in it was run ({_unpickler_reason(exc)})") from None
    except Exception as exc:  # truncated zip, garbage bytes, ...: torch raises RuntimeError and friends
        raise _refuse(path, f"not a readable torch weights file (truncated or corrupt?): {type(exc).__name__}: "
                            f"{str(exc).strip().splitlines()[0] if str(exc).strip() else ''}") from None
    if not isinstance(blob, dict) or blob.get("format") != FORMAT:
        raise _refuse(path, f"not a quadfail DDPG policy (format {blob.get('format') if isinstance(blob, dict) else type(blob).__name__!r})")
    if blob.get("format_version") != FORMAT_VERSION:
        raise _refuse(path, f"format version {blob.get('format_version')!r}, this code reads {FORMAT_VERSION}")
    try:
        metadata = json.loads(blob["metadata"])
        tensors = blob["tensors"]
        if not isinstance(metadata, dict) or not isinstance(tensors, dict):
            raise TypeError("metadata and tensors must be mappings")
    except (KeyError, TypeError, ValueError) as exc:
        raise _refuse(path, f"malformed contents ({exc})") from None
    if not all(isinstance(t, torch.Tensor) for t in tensors.values()):
        raise _refuse(path, "its tensors entry holds something other than tensors")
    if metadata.get("tensor_sha256") != tensor_digest(tensors):
        raise _refuse(path, "the weights do not match their recorded SHA-256: the file is corrupt")
    return policy_from_parts(tensors, metadata, str(path))


def policy_from_parts(tensors: dict[str, Any], metadata: dict[str, Any], source: str = "<memory>") -> Policy:
    """Check metadata against this code's spec and build the Policy (PolicyFileError if they disagree)."""
    try:
        obs, act, arch = metadata["observation"], metadata["action"], metadata["architecture"]
        offset, scale, clip = feature_normalisation()
        if list(obs["features"]) != list(FEATURE_NAMES) or obs["feature_version"] != FEATURE_VERSION:
            raise _refuse(source, f"its features {obs['features']} (version {obs['feature_version']}) are not this "
                                  f"code's {list(FEATURE_NAMES)} (version {FEATURE_VERSION})")
        norm = obs["normalisation"]
        if (not np.allclose(norm["offset"], offset) or not np.allclose(norm["scale"], scale)
                or float(norm["clip"]) != clip):
            raise _refuse(source, "its feature normalisation differs from this code's")
        if obs["canonical_failed_rotor"] != CANONICAL_FAILED_ROTOR:
            raise _refuse(source, f"trained for failed rotor {obs['canonical_failed_rotor']}, this code maps onto "
                                  f"rotor {CANONICAL_FAILED_ROTOR}")
        period = float(obs["control_period_s"])
        if not (math.isfinite(period) and period > 0):
            raise _refuse(source, f"bad control period {period}")
        if act["actor_outputs"] != N_OUTPUTS:
            raise _refuse(source, f"{act['actor_outputs']} actor outputs, expected {N_OUTPUTS}")
        lo, hi = (float(x) for x in act["range_radps"])
        sizes = [int(s) for s in arch["sizes"]]
        if sizes[0] != N_FEATURES or sizes[-1] != N_OUTPUTS or len(sizes) < 2 or min(sizes) < 1:
            raise _refuse(source, f"architecture {sizes} does not read {N_FEATURES} features into {N_OUTPUTS} outputs")
        if arch.get("hidden_activation") != "relu" or arch.get("output_activation") != "sigmoid":
            raise _refuse(source, "only relu hidden layers with a sigmoid output are supported")
        if not isinstance(metadata["vehicle"], dict):
            raise _refuse(source, "no vehicle record")
        if (lo, hi) != tuple(metadata["vehicle"]["rotor_speed_range_radps"]):
            raise _refuse(source, "its action range is not its vehicle's rotor-speed range")
    except PolicyFileError:
        raise
    except (KeyError, TypeError, ValueError, IndexError) as exc:
        raise _refuse(source, f"incomplete metadata ({type(exc).__name__}: {exc})") from None
    names = layer_names(len(sizes) - 1)
    expected = {n for pair in names for n in pair}
    if set(tensors) != expected:
        raise _refuse(source, f"tensors {sorted(tensors)} do not match the architecture's {sorted(expected)}")
    layers = []
    for i, (wn, bn) in enumerate(names):
        w = np.asarray(tensors[wn].detach().cpu().double().numpy() if hasattr(tensors[wn], "detach") else tensors[wn],
                       dtype=np.float64)
        b = np.asarray(tensors[bn].detach().cpu().double().numpy() if hasattr(tensors[bn], "detach") else tensors[bn],
                       dtype=np.float64)
        if w.shape != (sizes[i + 1], sizes[i]) or b.shape != (sizes[i + 1],):
            raise _refuse(source, f"layer {i}: shapes {w.shape}, {b.shape}, expected {(sizes[i + 1], sizes[i])}, "
                                  f"{(sizes[i + 1],)}")
        if not (np.all(np.isfinite(w)) and np.all(np.isfinite(b))):
            raise _refuse(source, f"layer {i} has non-finite weights")
        layers.append((w, b))
    return Policy(layers, metadata, source)


# ----------------------------------------------------------------------------------------------
# The controller
# ----------------------------------------------------------------------------------------------

class DDPGController(Controller):
    """The shipped DDPG policy (or `policy`, a Policy or a file) for a vehicle that lost a rotor; the
    nominal baseline while all rotors are healthy. `$QUADFAIL_DDPG_POLICY` overrides the shipped file.
    hold: the position loop around the policy (`position_hold.py`; NO_HOLD: the policy alone)."""
    name = "ddpg"


    def __init__(self, vehicle: Vehicle, target: Target, policy: Policy | str | Path | None = None,
                 assumed_failed_rotor: int = CANONICAL_FAILED_ROTOR, hold: PositionHold = PositionHold()):
        super().__init__(vehicle, target)
        from quadfail_controller.baseline import BaselineController

        if policy is None:
            policy = os.environ.get(ENV_POLICY) or shipped_policy_path()
        if not isinstance(policy, Policy):
            policy = load_policy(policy)
        policy.check_vehicle(vehicle)
        self.policy = policy
        frames = symmetry_frames(vehicle)
        self._sdiag = np.stack([f.diag for f in frames])
        self._dets = np.array([f.det for f in frames])
        self._perms = np.stack([f.perm for f in frames])
        self._offset, self._scale, self._clip = feature_normalisation()
        self._lo, self._hi = vehicle.rotor_speed_min_radps, vehicle.rotor_speed_max_radps
        self._target_alt = float(target.altitude_m)
        self.hold = hold
        self._hold = hold.packed(target.x_m, target.y_m, vehicle.gravity_mps2)
        if assumed_failed_rotor not in range(1, N_ROTORS + 1):
            raise ValueError(f"assumed_failed_rotor must be 1..4, got {assumed_failed_rotor}")
        self.assumed_failed_rotor = assumed_failed_rotor
        self.baseline = BaselineController(vehicle, target)
        self._failed = np.zeros(0, dtype=np.int64)

    def reset(self, n: int) -> None:
        self.baseline.reset(n)
        self._failed = np.zeros(n, dtype=np.int64)

    def set_target(self, target: Target) -> None:
        super().set_target(target)
        self._target_alt = float(target.altitude_m)  # yaw is the baseline's only (the body spins)
        self._hold[TARGET_X], self._hold[TARGET_Y] = target.x_m, target.y_m
        self.baseline.set_target(target)

    def act(self, obs: Observation, period_s: float) -> np.ndarray:
        if abs(period_s - self.policy.control_period_s) > 1e-9:
            raise ValueError(f"the DDPG policy was trained for a {self.policy.control_period_s} s control period, "
                             f"not {period_s} s")
        states = obs.state if (obs.state.dtype == np.float64 and obs.state.flags.c_contiguous) else \
            np.ascontiguousarray(obs.state, dtype=np.float64)
        n = states.shape[0]
        if self._failed.shape[0] != n:
            self._failed = np.zeros(n, dtype=np.int64)
        failed = self._failed
        if obs.rotor_health is None:
            failed[:] = self.assumed_failed_rotor - 1
            out = np.empty((n, N_ROTORS))
        else:
            _failed_rotors(np.ascontiguousarray(obs.rotor_health, dtype=np.float64), FAILED_BELOW, failed)
            out = (_spin_up_weak_rotors(self.baseline.act(obs, period_s), obs.rotor_health,
                                       self.vehicle.rotor_speed_max_radps, FAILED_BELOW)
                   if (failed < 0).any() else np.empty((n, N_ROTORS)))  # weakened rotors spun up, lost ones not
        kernel = _policy_batch_parallel if n >= PARALLEL_FROM else _policy_batch
        kernel(states, failed, self._target_alt, self._sdiag, self._dets, self._perms, self._offset,
               self._scale, self._clip, self.policy.flat, self.policy.sizes, self._lo, self._hi, self._lo, out,
               self._hold)
        return out


def _spin_up_weak_rotors(rotor_speed_cmd, health, max_speed_radps, lost_below):
    from quadfail_controller.baseline import spin_up_weak_rotors  # imported late, as BaselineController is

    return spin_up_weak_rotors(rotor_speed_cmd, health, max_speed_radps, lost_below)
