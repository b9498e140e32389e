"""The `quadfail` command's contract for errors: a user's mistake is one line and exit 2; a bug keeps
its traceback and exits 1."""

from __future__ import annotations

import subprocess
import sys

import pytest

from quadfail_cli import main as cli


def run_cli(*args: str, timeout: float = 300.0) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-m", "quadfail_cli.main", *args], capture_output=True, text=True,
                          timeout=timeout)


def assert_one_line_error(proc: subprocess.CompletedProcess, command: str, *words: str) -> None:
    assert proc.returncode == 2, proc.stderr
    lines = proc.stderr.strip().splitlines()
    assert len(lines) == 1, proc.stderr
    assert lines[0].startswith(f"quadfail {command}: error: "), lines[0]
    for word in words:
        assert word in lines[0], lines[0]
    assert "Traceback" not in proc.stderr


def test_bad_scenario_file_is_one_line(tmp_path):
    bad = tmp_path / "bad.yaml"
    bad.write_text("name: bad\nvehicle: hummingbird\ncontroller: dp\nduration_s: -1\ncontrol_rate_hz: 100\n")
    assert_one_line_error(run_cli("eval", str(bad)), "eval", "duration_s", str(bad))


def test_missing_scenario_is_one_line():
    assert_one_line_error(run_cli("eval", "no_such_scenario"), "eval", "no_such_scenario")


def test_bad_override_is_one_line():
    assert_one_line_error(run_cli("eval", "nominal", "--runs", "0"), "eval", "runs")
    assert_one_line_error(run_cli("eval", "nominal", "--duration", "0.0001"), "eval", "duration")


def test_unknown_controller_is_one_line():
    assert_one_line_error(run_cli("eval", "nominal", "--controller", "nope"), "eval", "unknown controller 'nope'",
                          "dp")


def test_relaxed_hover_on_x500_is_refused_in_one_line(tmp_path):
    scenario = tmp_path / "x500.yaml"
    scenario.write_text("name: x500\nvehicle: x500\ncontroller: relaxed-hover\nduration_s: 1\n"
                        "control_rate_hz: 100\nfaults: [{rotor: 4, time_s: 0.5}]\n")
    assert_one_line_error(run_cli("eval", str(scenario)), "eval", "x500", "relaxed-hover cannot fly it")


def test_dp_on_x500_is_refused_in_one_line(tmp_path):
    scenario = tmp_path / "x500.yaml"
    scenario.write_text("name: x500\nvehicle: x500\ncontroller: dp\nduration_s: 1\ncontrol_rate_hz: 100\n")
    assert_one_line_error(run_cli("eval", str(scenario)), "eval", "x500")


def test_not_a_bag_is_one_line(tmp_path):
    (tmp_path / "junk.mcap").write_bytes(b"not an mcap file at all")
    for command in (("report",), ("resim",), ("bag", "detect"), ("replay",)):
        proc = run_cli(*command, str(tmp_path))
        assert_one_line_error(proc, command[0], str(tmp_path))


@pytest.mark.parametrize("exc", [KeyError("internal"), ValueError("internal"), IndexError(3)])
def test_internal_errors_keep_their_traceback(monkeypatch, exc):
    def broken(args):
        raise exc

    monkeypatch.setattr(cli, "cmd_vehicle", broken)
    with pytest.raises(type(exc)):
        cli.main(["vehicle"])


def test_internal_error_exits_1_with_traceback(tmp_path):
    # a broken command function stands in for a bug
    code = ("import sys\nfrom quadfail_cli import main as cli\n"
            "def broken(args):\n    return {}['missing']\n"
            "cli.cmd_vehicle = broken\n"
            "sys.exit(cli.main(['vehicle']))\n")
    proc = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120)
    assert proc.returncode == 1
    assert "Traceback" in proc.stderr and "KeyError: 'missing'" in proc.stderr


def test_bad_model_files_are_one_line(tmp_path):
    junk = tmp_path / "junk.pt"
    junk.write_bytes(b"not a policy")
    assert_one_line_error(run_cli("ddpg", "info", str(junk)), "ddpg info", str(junk))
    table = tmp_path / "junk.npz"
    table.write_bytes(b"not a table")
    assert_one_line_error(run_cli("dp", "show", str(table)), "dp", "junk")
