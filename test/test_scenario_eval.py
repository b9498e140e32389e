"""Scenario files and batch evaluation (`quadfail eval`)."""

import json
import math

import numpy as np
import pytest
import yaml

from quadfail_cli.main import main as quadfail
from quadfail_core.errors import ConfigError
from quadfail_core.paths import scenarios_dir
from quadfail_core.scenario import load_scenario, scenario_from_dict
from quadfail_eval.runner import run_scenario

SHIPPED = sorted(str(p.relative_to(scenarios_dir())) for p in scenarios_dir().rglob("*.yaml"))


def nominal_dict():
    return yaml.safe_load((scenarios_dir() / "nominal.yaml").read_text())


def test_every_rotor_of_every_table3_row_is_shipped():
    table3 = [s for s in SHIPPED if s.startswith("table3/")]
    assert len(table3) == 20
    for row in ("ic1_u", "ic2_v", "ic3_w", "ic4_phi", "ic5_theta"):
        for rotor in range(1, 5):
            sc = load_scenario(f"table3/{row}_rotor{rotor}.yaml")
            assert [f.rotor for f in sc.faults] == [rotor]
            disturbed = {"ic1_u": 0, "ic2_v": 1, "ic3_w": 2, "ic4_phi": 6, "ic5_theta": 7}[row]
            assert sc.initial_state[disturbed] == (5.0 if disturbed < 3 else 0.35)


@pytest.mark.parametrize("name", SHIPPED)
def test_shipped_scenarios_load(name):
    sc = load_scenario(name)
    assert sc.runs >= 1 and sc.control_steps > 0
    assert sc.initial_states().shape == (sc.runs, 12)


@pytest.mark.parametrize("mutate, field", [
    (lambda d: d.pop("duration_s"), "duration_s"),
    (lambda d: d.update(runs=-3), "runs"),
    (lambda d: d.update(duration_s=float("nan")), "duration_s"),
    (lambda d: d.update(wind=3), "wind"),
    (lambda d: d["initial_state"].update(Zdot=1.0), "initial_state.Zdot"),
    (lambda d: d["faults"][0].update(rotor=5), r"faults\[0\].rotor"),
    (lambda d: d["faults"][0].update(effectiveness=1.5), r"faults\[0\].effectiveness"),
    (lambda d: d.update(sim_step_s=0.003), "sim_step_s"),
    (lambda d: d.update(randomize={"U": [5, -5]}), "randomize.U"),
])
def test_bad_scenario_names_the_field(mutate, field):
    data = nominal_dict()
    mutate(data)
    with pytest.raises(ConfigError, match=field):
        scenario_from_dict(data, "bad.yaml")


def test_randomised_runs_are_per_run_and_seeded():
    sc = load_scenario("random_1000").with_overrides(runs=5)
    states = sc.initial_states()
    assert np.array_equal(states, sc.initial_states())
    assert np.array_equal(states[3], sc.initial_state_of(3))
    assert len({tuple(s) for s in states}) == 5
    assert np.all(np.abs(states[:, 0]) <= 5.0) and np.all(np.abs(states[:, 6]) <= 0.35)


def test_baseline_holds_healthy_hover():
    result = run_scenario(load_scenario("healthy_hover").with_overrides(duration_s=20.0))
    run = result.runs[0]
    assert run.success and run.termination == "none"
    low, high = run.altitude_band_m
    assert 99.0 < low <= high < 101.0
    assert run.hover_time_s == 20.0


def test_baseline_loses_the_vehicle_after_a_rotor_loss():
    result = run_scenario(load_scenario("nominal").with_overrides(duration_s=30.0))
    run = result.runs[0]
    assert not run.success
    assert run.termination in ("ground", "tumbled")
    assert run.hover_time_s < 30.0 and run.outcome.startswith("lost")


def test_batch_equals_single_runs():
    sc = load_scenario("random_1000").with_overrides(runs=6, duration_s=3.0, controller="baseline")
    batch = run_scenario(sc, trace_runs=6)
    for k in (0, 4):
        single_sc = sc.with_overrides(runs=1, initial_state=sc.initial_state_of(k), randomize={})
        single = run_scenario(single_sc, trace_runs=1)
        assert np.allclose(single.trace.state[:, 0], batch.trace.state[:, k], atol=1e-12, rtol=0)


def test_eval_cli_writes_json_and_plot(tmp_path, capsys):
    out, png = tmp_path / "m.json", tmp_path / "p.png"
    assert quadfail(["eval", "healthy_hover", "--duration", "2", "--out", str(out), "--plot", str(png)]) == 0
    data = json.loads(out.read_text())
    run = data["runs"][0]
    for key in ("hover_time_s", "success", "altitude_band_m", "horizontal_drift_m", "peak_yaw_rate_radps",
                "touchdown_speed_mps", "time_in_band_s"):
        assert key in run
    assert data["summary"]["success_rate"] == 1.0 and math.isclose(data["summary"]["hover_time_s"]["min"], 2.0)
    assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    assert "healthy_hover" in capsys.readouterr().out


def test_eval_cli_refuses_bad_scenario_in_words(tmp_path, capsys):
    bad = tmp_path / "bad.yaml"
    data = nominal_dict()
    data["mass"] = 1.0
    bad.write_text(yaml.safe_dump(data))
    assert quadfail(["eval", str(bad)]) == 2
    assert "unknown key 'mass'" in capsys.readouterr().err


def test_infeasible_vehicle_is_reported_in_words(tmp_path):
    sc = load_scenario("nominal").with_overrides(vehicle="x500", duration_s=2.0)
    from quadfail_eval.report import format_table
    table = format_table(run_scenario(sc))
    assert "static balance carries only 0.87" in table
