"""The DP lookup controller: symmetry, build and convergence, flight, batch invariance, the table file."""

import json
import zipfile

import numpy as np
import pytest

from quadfail_cli.main import main as quadfail
from quadfail_controller.base import Controller, Observation
from quadfail_controller.dp import kernels
from quadfail_controller.dp.frame import reduced_attitude, state_from_reduced
from quadfail_controller.dp.policy import DPController, default_table_path
from quadfail_controller.dp.table import TableError, load_table
from quadfail_controller.registry import available_controllers, make_controller
from quadfail_controller.symmetry import symmetry_transform
from quadfail_core.scenario import load_scenario
from quadfail_core.state import ZN
from quadfail_core.vehicle import load_vehicle
from quadfail_eval.runner import run_scenario
from quadfail_sim.simulator import BatchSimulator


@pytest.fixture(scope="module")
def small_table(tmp_path_factory, vehicle):
    """A coarse table built through the CLI (seconds)."""
    out = tmp_path_factory.mktemp("dp") / "small.npz"
    assert quadfail(["dp", "build", "--small", "--quiet", "--out", str(out)]) == 0
    return load_table(out, vehicle)


def test_symmetry_maps_every_rotor_loss_onto_rotor_4(vehicle):
    """Losing rotor k, seen through S_k, is losing rotor 4: same reduced trajectory, same altitude."""
    rng = np.random.default_rng(1)
    att = np.column_stack([rng.uniform(-0.3, 0.3, (4, 2)), rng.uniform(-3, 3, (4, 2)), rng.uniform(0, 20, 4)])
    cmd_table = rng.uniform(300, 800, (4, 3))  # rotors a, b, opposite
    for rotor in (1, 2, 3):
        frame = symmetry_transform(vehicle, rotor)
        assert frame is not None and frame.roles[3] == rotor - 1
        canonical = state_from_reduced(att, climb_mps=rng.uniform(-2, 2, 4))
        physical = canonical.copy()  # the same motion in rotor k's body axes: v -> S^T v, omega -> det S^T omega
        physical[:, 0:3] = canonical[:, 0:3] @ frame.matrix
        physical[:, 3:6] = frame.det * canonical[:, 3:6] @ frame.matrix
        n = reduced_attitude(canonical)[:, :2]
        up = np.column_stack([n, -np.sqrt(1 - (n ** 2).sum(1))]) @ frame.matrix
        physical[:, 7] = np.arcsin(up[:, 0])
        physical[:, 6] = np.arctan2(-up[:, 1], -up[:, 2])
        runs = []
        for state, roles, lost in ((canonical, (0, 1, 2), 3), (physical, frame.roles[:3], rotor - 1)):
            cmd = np.zeros((4, 4))
            cmd[:, list(roles)] = cmd_table
            sim = BatchSimulator(vehicle, 4)
            sim.reset(state, cmd)
            health = np.ones((4, 4))
            health[:, lost] = 0.0
            sim.set_effectiveness(health)
            for _ in range(30):
                sim.step(cmd, 0.01)
            runs.append(sim.state.copy())
        np.testing.assert_allclose(reduced_attitude(runs[1], frame.matrix), reduced_attitude(runs[0]), atol=1e-9)
        np.testing.assert_allclose(runs[1][:, ZN], runs[0][:, ZN], atol=1e-9)


def test_small_table_converges(small_table):
    for part in ("attitude", "altitude"):
        meta = small_table.meta[part]
        residuals = small_table.arrays[f"{part}_residuals"]
        assert meta["converged"] and len(residuals) == meta["backups"]
        scale = np.abs(small_table.arrays[f"{part}_value"]).max()
        assert residuals[-1] <= 1e-6 * scale
        assert residuals[-1] < 1e-3 * residuals[0]
    assert small_table.meta["covers_rotors"] == [1, 2, 3, 4]
    assert small_table.meta["vehicle"]["name"] == "hummingbird"
    assert small_table.meta["build"]["seconds"] > 0 and small_table.meta["build"]["software_version"]


class ConstantSpeed(Controller):
    """Every healthy rotor at the four-rotor hover speed, the lost one stopped: no control at all."""

    name = "constant"

    def reset(self, n):
        pass

    def act(self, obs, period_s):
        cmd = np.full((len(obs.state), 4), self.vehicle.hover_rotor_speed_radps)
        if obs.rotor_health is not None:
            cmd[obs.rotor_health < 0.5] = 0.0
        return cmd


def test_small_table_beats_constant_speed_on_nominal(small_table, vehicle):
    sc = load_scenario("nominal").with_overrides(duration_s=60.0)
    dp = run_scenario(sc, DPController(vehicle, sc.target, table=small_table)).runs[0]
    const = run_scenario(sc, ConstantSpeed(vehicle, sc.target)).runs[0]
    assert dp.success and dp.hover_time_s == 60.0
    lo, hi = dp.altitude_band_m
    assert lo >= 98.0 and hi <= 102.0
    assert const.time_in_band_s < 10.0 and not const.success


def test_batched_equals_single(small_table, vehicle):
    sc = load_scenario("random_1000").with_overrides(runs=16)
    ctrl = DPController(vehicle, sc.target, table=small_table)
    states = sc.initial_states()
    health = np.ones((16, 4))
    health[np.arange(16), np.arange(16) % 4] = 0.0
    health[3] = 1.0  # one healthy vehicle: flown by the baseline
    ctrl.reset(16)
    batch = ctrl.act(Observation(0.0, states, health), 0.01)
    for k in range(16):
        ctrl.reset(1)
        single = ctrl.act(Observation(0.0, states[k:k + 1], health[k:k + 1]), 0.01)
        np.testing.assert_allclose(single[0], batch[k], rtol=0, atol=1e-12)
    assert np.all(batch[np.arange(16) != 3, np.arange(16)[np.arange(16) != 3] % 4] == 0.0)


def test_registered_and_shipped_table_covers_every_rotor(vehicle):
    path = default_table_path(vehicle)
    table = load_table(path, vehicle)
    assert table.meta["covers_rotors"] == [1, 2, 3, 4]
    assert table.meta["attitude"]["converged"] and table.meta["altitude"]["converged"]
    ctrl = make_controller("dp", vehicle, load_scenario("nominal").target)
    assert isinstance(ctrl, DPController) and ctrl.table.path == path
    assert {"dp", "dp-paper"} <= set(available_controllers())


# --- the file ---------------------------------------------------------------------------------------
@pytest.fixture
def table_copy(small_table, tmp_path):
    npz, meta = small_table.save(tmp_path / "t.npz")
    return npz, meta


def test_round_trip(table_copy, vehicle, small_table):
    npz, _ = table_copy
    again = load_table(npz, vehicle)
    for name, a in small_table.arrays.items():
        np.testing.assert_array_equal(again.arrays[name], a)


def test_truncated_file_is_refused(table_copy):
    npz, _ = table_copy
    data = npz.read_bytes()
    npz.write_bytes(data[: len(data) // 2])
    with pytest.raises(TableError, match="corrupt or truncated"):
        load_table(npz)


def test_corrupt_array_is_refused(table_copy):
    npz, _ = table_copy
    with np.load(npz) as z:
        arrays = {k: z[k] for k in z.files}
    arrays["attitude_policy"] = arrays["attitude_policy"].copy()
    arrays["attitude_policy"][5, 0] += 0.25
    np.savez(npz, **arrays)
    with pytest.raises(TableError, match=r"attitude_policy.*does not match its metadata"):
        load_table(npz)


def test_corrupt_zip_bytes_are_refused(table_copy):
    npz, _ = table_copy
    data = bytearray(npz.read_bytes())
    with zipfile.ZipFile(npz) as z:
        info = z.getinfo("attitude_policy.npy")
    data[info.header_offset + 200] ^= 0xFF  # inside the compressed member
    npz.write_bytes(bytes(data))
    with pytest.raises(TableError, match=r"attitude_policy|corrupt"):
        load_table(npz)


def test_bad_metadata_is_refused(table_copy):
    npz, meta = table_copy
    text = meta.read_text()
    meta.write_text(text[:100])
    with pytest.raises(TableError, match="not readable JSON"):
        load_table(npz)
    doc = json.loads(text)
    doc["format_version"] = 99
    meta.write_text(json.dumps(doc))
    with pytest.raises(TableError, match="format version 99"):
        load_table(npz)
    meta.unlink()
    with pytest.raises(TableError, match="no metadata file"):
        load_table(npz)


executed: list[str] = []


class Payload:
    def __reduce__(self):
        return (executed.append, ("unpickled",))


def test_pickled_object_array_is_refused_without_running_it(table_copy):
    npz, _ = table_copy
    with np.load(npz) as z:
        arrays = {k: z[k] for k in z.files}
    arrays["altitude_policy"] = np.array([Payload(), Payload()], dtype=object)
    np.savez(npz, **arrays)  # numpy pickles object arrays: the payload is in the file
    assert b"append" in zipfile.ZipFile(npz).read("altitude_policy.npy")
    with pytest.raises(TableError, match=r"altitude_policy.*not plain numbers"):
        load_table(npz)
    assert executed == []


def test_table_for_another_vehicle_is_refused(small_table):
    x500 = load_vehicle("x500")
    with pytest.raises(TableError, match="built for vehicle 'hummingbird', not 'x500'"):
        DPController(x500, load_scenario("nominal").target, table=small_table)
    quadratic = load_vehicle("hummingbird", thrust_model="quadratic")
    with pytest.raises(TableError, match=r"other parameters.*thrust_model"):
        small_table.check_vehicle(quadratic)


def test_no_table_for_a_vehicle_says_how_to_build_one():
    with pytest.raises(TableError, match="quadfail dp build --vehicle x500"):
        make_controller("dp", load_vehicle("x500"), load_scenario("nominal").target)


def test_table_for_another_rotor_is_refused_without_symmetry(small_table, vehicle):
    meta = dict(small_table.meta, symmetric_frame=False, failed_rotor=4)
    table = type(small_table)(small_table.arrays, meta, small_table.path)
    ctrl = DPController(vehicle, load_scenario("nominal").target, table=table)
    state = np.zeros((1, 12))
    state[0, ZN] = -100.0
    ctrl.reset(1)
    ctrl.act(Observation(0.0, state, np.array([[1.0, 1.0, 1.0, 0.0]])), 0.01)  # its own rotor: fine
    with pytest.raises(TableError, match="not rotor 1"):
        ctrl.act(Observation(0.0, state, np.array([[0.0, 1.0, 1.0, 1.0]])), 0.01)


def test_interpolation_is_exact_on_nodes_and_linear_between():
    nodes, counts = np.array([0.0, 1.0, 3.0, -1.0, 1.0]), np.array([3, 2])
    values = np.array([[1.0, 0.0], [2.0, 0.0], [3.0, 0.0], [5.0, 1.0], [7.0, 2.0], [11.0, 4.0]])  # f(x_i, y_j)
    floats, ints = kernels.pack_table(values, nodes, counts)
    out, work = np.empty(2), np.empty(8)

    def at(x, y):
        kernels.lookup(floats, ints, np.array([x, y]), out, work)
        return out.copy()

    np.testing.assert_array_equal(at(1.0, 1.0), [5.0, 1.0])
    np.testing.assert_allclose(at(2.0, 0.0), [0.25 * (3 + 5 + 7 + 11), 0.25 * (0 + 1 + 2 + 4)])
    np.testing.assert_array_equal(at(9.0, -9.0), [7.0, 2.0])  # clamped to the grid's edge
    np.testing.assert_array_equal(at(np.nan, -1.0), [1.0, 0.0])  # NaN: first node, never out of bounds


def tiny_config():
    from dataclasses import replace

    from quadfail_controller.dp.build import AltitudeSpec, AttitudeSpec, BuildConfig

    small = BuildConfig.small()
    return replace(small, attitude=AttitudeSpec(tilt_nodes=(-0.5, -0.1, 0.0, 0.1, 0.5), rate_nodes=(-6.0, 0.0, 6.0),
                                                spin_nodes=(0.0, 19.0), differential_n=(-1.0, 0.0, 1.0),
                                                opposite_n=(0.0,)),
                   altitude=AltitudeSpec(error_nodes=(-10.0, -1.0, 0.0, 1.0, 10.0), climb_nodes=(-4.0, 0.0, 4.0),
                                         accel_mps2=(-2.0, 0.0, 2.0)))


def test_build_is_deterministic_and_symmetric(vehicle):
    from quadfail_controller.dp.build import build_table

    config = tiny_config()
    first = build_table(vehicle, 4, config, progress=False)
    again = build_table(vehicle, 4, config, progress=False)
    for name in ("attitude_policy", "attitude_value", "altitude_policy", "altitude_value"):
        np.testing.assert_array_equal(first.arrays[name], again.arrays[name])
    mirrored = build_table(vehicle, 1, config, progress=False)  # simulated with rotor 1 lost, seen through S_1
    assert mirrored.meta["failed_rotor"] == 1 and mirrored.meta["symmetric_frame"]
    np.testing.assert_allclose(mirrored.arrays["attitude_value"], first.arrays["attitude_value"], rtol=1e-6)
    np.testing.assert_allclose(mirrored.arrays["altitude_value"], first.arrays["altitude_value"], rtol=1e-6)
