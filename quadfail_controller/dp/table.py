"""The DP table on disk: `NAME.npz` (plain numeric arrays) + `NAME.json` (metadata), and its checks.

Loading never executes anything from the files: the metadata is JSON, the arrays are read with
`np.load(allow_pickle=False)` (an object array, which would need unpickling, is refused), and each
array must have the dtype, shape and SHA-256 that the metadata records. Then the grids are checked
for consistency and the table's vehicle against the vehicle it is to fly. Every refusal is a
`TableError` whose message says which file and what is wrong.
"""

from __future__ import annotations

import hashlib
import json
import math
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from quadfail_core.errors import UserError
from quadfail_core.vehicle import Vehicle

FORMAT = "quadfail-dp-table"
FORMAT_VERSION = 1
ARRAYS = {  # name: (dtype, number of dimensions)
    "attitude_nodes": ("float64", 1), "attitude_counts": ("int64", 1), "attitude_policy": ("float64", 2),
    "attitude_value": ("float64", 1), "attitude_actions": ("float64", 2), "attitude_residuals": ("float64", 1),
    "altitude_nodes": ("float64", 1), "altitude_counts": ("int64", 1), "altitude_policy": ("float64", 2),
    "altitude_value": ("float64", 1), "altitude_actions": ("float64", 1), "altitude_residuals": ("float64", 1),
}
ATTITUDE_STATE = ("n_x", "n_y", "w_x", "w_y", "s")
ALTITUDE_STATE = ("altitude_error_m", "climb_rate_mps")


class TableError(UserError, ValueError):
    """A DP table that cannot be used, and why."""


def vehicle_parameters(vehicle: Vehicle) -> dict:
    """Every vehicle number the table's transitions depend on, as plain JSON data."""
    b = vehicle.blade
    return {
        "mass_kg": vehicle.mass_kg, "gravity_mps2": vehicle.gravity_mps2,
        "inertia_kgm2": [vehicle.inertia_xx, vehicle.inertia_yy, vehicle.inertia_zz, vehicle.inertia_xz],
        "rotor_position_m": vehicle.rotor_position_m.tolist(), "rotor_spin": vehicle.rotor_spin.tolist(),
        "thrust_constant": vehicle.thrust_constant, "moment_constant_m": vehicle.moment_constant_m,
        "rotor_speed_min_radps": vehicle.rotor_speed_min_radps, "rotor_speed_max_radps": vehicle.rotor_speed_max_radps,
        "motor_time_constant_up_s": vehicle.motor_time_constant_up_s,
        "motor_time_constant_down_s": vehicle.motor_time_constant_down_s,
        "rotor_inertia_kgm2": vehicle.rotor_inertia_kgm2, "rotor_drag_coefficient": vehicle.rotor_drag_coefficient,
        "angular_drag_nms2": vehicle.angular_drag_nms2.tolist(),
        "blade": [b.radius_m, b.chord_m, b.blades, b.lift_slope_per_rad, b.twist_rad],
        "air_density_kgpm3": vehicle.air_density_kgpm3, "thrust_model": vehicle.thrust_model,
    }


def _differences(a, b, path="") -> list[str]:
    if isinstance(a, dict) and isinstance(b, dict):
        out = []
        for key in sorted(set(a) | set(b)):
            if key not in a or key not in b:
                out.append(f"{path}{key} (only in {'the table' if key in a else 'the vehicle'})")
            else:
                out += _differences(a[key], b[key], f"{path}{key}.")
        return out
    if isinstance(a, list) and isinstance(b, list):
        if len(a) != len(b):
            return [path.rstrip(".")]
        return [d for x, y in zip(a, b, strict=True) for d in _differences(x, y, path)][:1]
    if isinstance(a, (int, float)) and isinstance(b, (int, float)) and not isinstance(a, bool):
        return [] if math.isclose(a, b, rel_tol=1e-9, abs_tol=1e-12) else [f"{path.rstrip('.')} ({a!r} vs {b!r})"]
    return [] if a == b else [f"{path.rstrip('.')} ({a!r} vs {b!r})"]


def _sha256(array: np.ndarray) -> str:
    return hashlib.sha256(np.ascontiguousarray(array).tobytes()).hexdigest()


@dataclass
class Table:
    arrays: dict[str, np.ndarray]
    meta: dict
    path: Path | None = None

    @property
    def vehicle_name(self) -> str:
        return self.meta["vehicle"]["name"]

    @property
    def failed_rotor(self) -> int:
        return int(self.meta["failed_rotor"])

    @property
    def symmetric_frame(self) -> bool:
        return bool(self.meta["symmetric_frame"])

    def grid(self, which: str) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """(nodes, starts, counts, strides) of the 'attitude' or 'altitude' grid."""
        counts = self.arrays[f"{which}_counts"].astype(np.int64)
        starts = np.concatenate([[0], np.cumsum(counts)[:-1]]).astype(np.int64)
        strides = np.array([int(np.prod(counts[d + 1:])) for d in range(len(counts))], dtype=np.int64)
        return np.ascontiguousarray(self.arrays[f"{which}_nodes"]), starts, counts, strides

    def check_vehicle(self, vehicle: Vehicle) -> None:
        where = f"DP table {self.path or '<memory>'}"
        if vehicle.name != self.vehicle_name:
            raise TableError(f"{where} was built for vehicle {self.vehicle_name!r}, not {vehicle.name!r}; "
                             f"build one with `quadfail dp build --vehicle {vehicle.name}`")
        diff = _differences(self.meta["vehicle"]["parameters"], vehicle_parameters(vehicle))
        if diff:
            raise TableError(f"{where} was built for a {self.vehicle_name} with other parameters than this one "
                             f"(differs in {', '.join(diff[:6])}); rebuild it with `quadfail dp build --vehicle "
                             f"{vehicle.source or vehicle.name}`")

    def save(self, path: Path) -> tuple[Path, Path]:
        """Write NAME.npz and NAME.json (the metadata with every array's dtype, shape and SHA-256)."""
        path = Path(path)
        npz, meta_path = path.with_suffix(".npz"), path.with_suffix(".json")
        npz.parent.mkdir(parents=True, exist_ok=True)
        meta = dict(self.meta)
        meta["arrays"] = {name: {"dtype": str(a.dtype), "shape": list(a.shape), "sha256": _sha256(a)}
                          for name, a in sorted(self.arrays.items())}
        arrays: dict[str, Any] = self.arrays  # (numpy's stub would take a key for its allow_pickle)
        with open(npz, "wb") as f:
            np.savez_compressed(f, **arrays)
        meta_path.write_text(json.dumps(meta, indent=1, sort_keys=True) + "\n")
        self.meta, self.path = meta, npz
        return npz, meta_path


def load_table(path: str | Path, vehicle: Vehicle | None = None) -> Table:
    """Read and check a table (NAME.npz beside NAME.json; either path names it). Raises TableError."""
    path = Path(path)
    npz, meta_path = path.with_suffix(".npz"), path.with_suffix(".json")
    if not npz.is_file():
        raise TableError(f"DP table {npz} does not exist")
    if not meta_path.is_file():
        raise TableError(f"DP table {npz} has no metadata file {meta_path.name} beside it")
    try:
        meta = json.loads(meta_path.read_text())
    except (OSError, UnicodeDecodeError, json.JSONDecodeError) as exc:
        raise TableError(f"DP table metadata {meta_path} is not readable JSON: {exc}") from exc
    if not isinstance(meta, dict) or meta.get("format") != FORMAT:
        found = meta.get("format") if isinstance(meta, dict) else None
        raise TableError(f"{meta_path} is not a quadfail DP table (format is {found!r})")
    if meta.get("format_version") != FORMAT_VERSION:
        raise TableError(f"DP table {meta_path} has format version {meta.get('format_version')!r}; this quadfail "
                         f"reads version {FORMAT_VERSION}: rebuild it with `quadfail dp build`")
    for key in ("vehicle", "failed_rotor", "symmetric_frame", "arrays"):
        if key not in meta:
            raise TableError(f"DP table metadata {meta_path} lacks {key!r}")
    recorded = meta["arrays"]

    arrays: dict[str, np.ndarray] = {}
    try:
        with np.load(npz, allow_pickle=False) as data:
            names = set(data.files)
            missing = sorted(set(ARRAYS) - names)
            if missing:
                raise TableError(f"DP table {npz} lacks arrays {', '.join(missing)}")
            for name, (dtype, ndim) in ARRAYS.items():
                try:
                    a = data[name]
                except ValueError as exc:
                    if "allow_pickle" not in str(exc):
                        raise
                    # an object array: loading it would unpickle, i.e. run code from the file
                    raise TableError(f"DP table {npz}: array {name!r} is not plain numbers ({exc}); refused, "
                                     f"nothing in it was executed") from exc
                if a.dtype != np.dtype(dtype) or a.ndim != ndim:
                    raise TableError(f"DP table {npz}: array {name!r} is {a.dtype} with {a.ndim} dimensions, "
                                     f"expected {dtype} with {ndim}")
                info = recorded.get(name)
                if not isinstance(info, dict) or list(a.shape) != info.get("shape") or _sha256(a) != info.get("sha256"):
                    raise TableError(f"DP table {npz}: array {name!r} does not match its metadata in "
                                     f"{meta_path.name} (shape or checksum): the files are corrupt or from "
                                     f"different builds")
                arrays[name] = a
    except TableError:
        raise
    except Exception as exc:  # zipfile, zlib, numpy header errors: nothing was executed, the file is bad
        raise TableError(f"DP table {npz} is corrupt or truncated: {type(exc).__name__}: {exc}") from exc

    table = Table(arrays, meta, npz)
    _check_grids(table)
    if vehicle is not None:
        table.check_vehicle(vehicle)
    return table


def _check_grids(table: Table) -> None:
    where = f"DP table {table.path}"
    for which, dims, cols in (("attitude", len(ATTITUDE_STATE), 2), ("altitude", len(ALTITUDE_STATE), 1)):
        nodes, counts = table.arrays[f"{which}_nodes"], table.arrays[f"{which}_counts"]
        policy, value = table.arrays[f"{which}_policy"], table.arrays[f"{which}_value"]
        if len(counts) != dims or np.any(counts < 2) or counts.sum() != len(nodes):
            raise TableError(f"{where}: {which} grid has axis sizes {counts.tolist()} for {len(nodes)} nodes "
                             f"({dims} axes of at least 2 nodes expected)")
        starts = np.concatenate([[0], np.cumsum(counts)[:-1]])
        for d in range(dims):
            axis = nodes[starts[d]:starts[d] + counts[d]]
            if not np.all(np.isfinite(axis)) or not np.all(np.diff(axis) > 0):
                raise TableError(f"{where}: {which} grid axis {d} is not finite and strictly increasing")
        points = int(np.prod(counts))
        if policy.shape != (points, cols) or value.shape != (points,):
            raise TableError(f"{where}: {which} policy has shape {policy.shape}, expected {(points, cols)}")
        if not np.all(np.isfinite(policy)):
            raise TableError(f"{where}: {which} policy holds non-finite actions")
