"""The multi-run studies: mechanics on short runs, the fits on exact data, and their error paths."""

from __future__ import annotations

import csv
import json
import math

import numpy as np
import pytest

from uwsnake.cli import main
from uwsnake.studies.averaging import fit_power, fit_proportional

_OPTIONS = {"cases": "[2]", "gaits": '["lateral_undulation"]', "average_window": "[4.0, 10.0]",
            "offset_windows": "[[10.0, 11.0]]", "figures": "true"}


def _comparison(**changes):
    opts = dict(_OPTIONS, **changes)
    body = "\n".join(f"{k} = {v}" for k, v in opts.items() if v is not None)
    return f'study = "model_comparison"\nduration = 12.0\noutput_step = 0.02\n[comparison]\n{body}\n'


SHORT_COMPARISON = _comparison()


def test_model_comparison_writes_tables_and_uses_the_complex_speed_for_the_current(tmp_path):
    src = tmp_path / "mc.toml"
    src.write_text(SHORT_COMPARISON)
    out = tmp_path / "out"
    assert main(["run", str(src), "--out", str(out), "--jobs", "1"]) == 0
    with open(out / "speeds.csv") as fh:
        rows = list(csv.DictReader(fh))
    assert len(rows) == 4                                     # 1 case x 1 gait x 2 models x (still, current)
    still = {r["model"]: r for r in rows if float(r["current_x"]) == 0.0}
    moving = {r["model"]: r for r in rows if float(r["current_x"]) != 0.0}
    v_comp = float(still["complex"]["mean_speed"])
    cx, cy = float(moving["complex"]["current_x"]), float(moving["complex"]["current_y"])
    assert math.hypot(cx, cy) == pytest.approx(0.7 * v_comp, rel=1e-6)
    assert math.degrees(math.atan2(cy, cx)) == pytest.approx(150.0)
    # Galilean invariance of the complex model: the speed through the water does not change with a current
    assert float(moving["complex"]["mean_speed_rel"]) == pytest.approx(v_comp, rel=1e-3)
    assert (out / "speeds.md").read_text().count("| 2 |") == 1
    assert (out / "figures" / "case2-lateral-undulation.png").stat().st_size > 0
    summary = json.loads((out / "summary.json").read_text())
    assert summary["status"] == "ok" and summary["metrics"]["n_runs"] == 4


@pytest.mark.parametrize("change, needle", [
    ({"cases": "[8]"}, "comparison.cases = [8]"),
    ({"gaits": '["crawl"]'}, "comparison.gaits"),
    ({"average_window": "[10.0, 40.0]"}, "comparison.average_window"),
    ({"curent_ratio": "0.5"}, "did you mean 'comparison.current_ratio'"),
])
def test_model_comparison_bad_options(tmp_path, capsys, change, needle):
    (tmp_path / "bad.toml").write_text(_comparison(**change))
    assert main(["run", str(tmp_path / "bad.toml"), "--out", str(tmp_path / "o")]) == 2
    err = capsys.readouterr().err
    assert needle in err and err.count("\n") == 1


def test_averaging_study_short(tmp_path):
    src = tmp_path / "avg.toml"
    src.write_text("""
study = "averaging"
duration = 40.0
output_step = 0.02
[averaging]
sweep_duration = 40.0
gaits = ["eel_like"]
[comparison]
average_window = [4.0, 40.0]       # 36 s: whole gait periods at 80, 100 and 120 deg/s
offset_windows = [[6.0, 9.0]]
""")
    out = tmp_path / "avg"
    assert main(["run", str(src), "--out", str(out), "--jobs", "1"]) == 0
    s = json.loads((out / "summary.json").read_text())
    fits = s["metrics"]["fits"]["eel_like"]["control_oriented"]
    # Corollary 2.4 on the control-oriented model: speed ~ alpha^2 and ~ omega
    assert fits["amplitude"]["power"]["exponent"] == pytest.approx(2.0, abs=0.05)
    assert fits["frequency"]["power"]["exponent"] == pytest.approx(1.0, abs=0.05)
    err = s["metrics"]["averaged_vs_control_oriented"]["rms_error"]
    assert err["v_t"] < 0.1 * 0.017                            # well below the forward speed (~1.7 cm/s)
    for f in ("fig2_14_averaged_vs_exact.png", "fig2_15_speed_vs_amplitude.png", "fig2_16_speed_vs_frequency.png"):
        assert (out / f).stat().st_size > 0


def test_fits_recover_exact_laws():
    x = np.array([0.03, 0.05, 0.08])
    f = fit_proportional(x ** 2, 7.0 * x ** 2)
    assert f["coefficient"] == pytest.approx(7.0) and f["r2"] == pytest.approx(1.0)
    p = fit_power(x, 3.0 * x ** 1.5)
    assert p["exponent"] == pytest.approx(1.5) and p["coefficient"] == pytest.approx(3.0)
    noisy = fit_proportional(x, np.array([1.0, -1.0, 1.0]))
    assert noisy["r2"] < 0.5
