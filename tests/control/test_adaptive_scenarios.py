"""The Chapter 5 stack from scenario files and the command line."""

from __future__ import annotations

import json

from uwsnake.cli import main


def test_adaptive_scenario_runs_and_logs_its_signals(tmp_path):
    out = tmp_path / "a"
    assert main(["run", "adaptive-delta50", "--out", str(out), "--set", "duration=30", "--no-plots"]) == 0
    header = (out / "timeseries.csv").read_text().splitlines()[0].split(",")
    for col in ("v_t", "theta_ref", "phi0", "lambda_dot", "joint_error_norm", "current_estimate_joint_x",
                "current_estimate_joint_y", "current_estimate_velocity_x", "current_estimate_velocity_y"):
        assert col in header
    s = json.loads((out / "summary.json").read_text())
    assert s["status"] == "ok"
    assert s["config"]["control"]["kind"] == "adaptive_backstepping"
    assert any("saturation" in w for w in s["warnings"])      # δ = 50°: g2' dips (reported, not fatal)
    assert "pe_velocity_run_min_eig" in s["metrics"]


def test_adaptive_scenario_input_errors(capsys):
    for sets, needle in ((["control.velocity_ref=0.03"], "control.velocity_ref"),
                         (["model='complex'"], "control-oriented model"),
                         (["joint_control={kp=1}"], "joint_control: not used"),
                         (["gait.frequency_deg_s=90"], "lambda_dot0")):
        assert main(["run", "adaptive-delta40", "--set", "duration=1"] + [a for s in sets for a in ("--set", s)]) == 2
        err = capsys.readouterr().err
        assert needle in err and err.count("\n") == 1, err
