"""report.html (issue 12): self-contained, with units, warnings and figures; checked in a real
headless browser (Chromium) where one is installed, skipped with the reason where not."""

from __future__ import annotations

import base64
import json
import re
import shutil
import subprocess
import tempfile
from pathlib import Path

import pytest
from matplotlib.figure import Figure

from uwsnake.cli import main
from uwsnake.plotting import save_figure
from uwsnake.report import render_report, write_report

_BROWSERS = ("chromium", "chromium-browser", "google-chrome", "google-chrome-stable")


def _browser() -> str | None:
    for name in _BROWSERS:
        path = shutil.which(name)
        if path:
            return path
    return None


def _png(path: Path) -> Path:
    fig = Figure(figsize=(2, 1.5))
    ax = fig.add_subplot()
    ax.plot([0, 1], [0, 1])
    ax.set_xlabel("time [s]")
    ax.set_ylabel("speed [m/s]")
    return save_figure(fig, path)


def _summary(**extra):
    doc = {"scenario": "demo", "status": "ok", "message": "", "uwsnake_version": "0.1.0", "git_revision": None,
           "created_utc": "2026-01-01T00:00:00Z",
           "metrics": {"mean_speed": 0.05, "final_theta": 0.5, "n_switches": 2, "saturation_message": "",
                       "final_position": [1.0, 2.0]},
           "metric_units": {"mean_speed": "m/s", "final_theta": "rad", "n_switches": "1"},
           "config": {"name": "demo", "model": "complex", "duration": 10.0,
                      "initial": {"position": [0.0, 0.0], "heading": 0.5}, "gait": {"frequency": 2.0}},
           "units": {"t": "s", "theta": "rad", "phi_1": "rad"},
           "warnings": ["something <odd> & worth knowing"]}
    doc.update(extra)
    return doc


def test_report_is_self_contained_with_units_and_escaped_warnings(tmp_path):
    png = _png(tmp_path / "overview.png")
    text = render_report(_summary(), [png])
    assert text.startswith("<!DOCTYPE html>")
    srcs = re.findall(r'(?:src|href)="([^"]*)"', text)
    assert srcs and all(s.startswith("data:") for s in srcs), srcs       # nothing outside the file
    b64 = re.search(r'src="data:image/png;base64,([^"]+)"', text).group(1)
    assert base64.b64decode(b64) == png.read_bytes()
    assert "something &lt;odd&gt; &amp; worth knowing" in text
    assert "<td>final_theta</td><td class=\"num\">0.5 (28.6479 deg)</td><td>rad</td>" in text
    assert "<td>initial.heading</td><td>0.5 (28.6479 deg)</td><td>rad</td>" in text
    assert "<td>gait.frequency</td><td>2 (114.592 deg/s)</td><td>rad/s</td>" in text
    assert "<td>duration</td><td>10</td><td>s</td>" in text


def test_report_shows_the_thesis_reference_beside_the_metric(tmp_path):
    text = render_report(_summary(scenario="case2-complex-eel-like"), [])
    assert "Table 2.6, Case 2" in text and "<th>thesis</th>" in text


def test_write_report_needs_a_summary(tmp_path):
    with pytest.raises(FileNotFoundError, match="summary.json: no such file"):
        write_report(tmp_path)
    (tmp_path / "summary.json").write_text("{not json")
    with pytest.raises(ValueError, match="not valid JSON"):
        write_report(tmp_path)


def test_report_command_rebuilds_from_summary_and_pngs(tmp_path, capsys):
    (tmp_path / "summary.json").write_text(json.dumps(_summary()))
    _png(tmp_path / "overview.png")
    _png(tmp_path / "extra.png")
    assert main(["report", str(tmp_path)]) == 0
    text = (tmp_path / "report.html").read_text()
    assert text.count("<img ") == 2 and text.index("overview.png") < text.index("extra.png")
    assert main(["report", str(tmp_path / "nowhere")]) == 2
    assert "no such file" in capsys.readouterr().err


@pytest.fixture(scope="module")
def run_dir(tmp_path_factory):
    out = tmp_path_factory.mktemp("report-run") / "adaptive"
    assert main(["run", "adaptive-delta50", "--set", "duration=5", "--set", "solver.backend='python'",
                 "--out", str(out)]) == 0
    return out


def test_every_run_writes_a_report_with_its_figures_and_warnings(run_dir):
    text = (run_dir / "report.html").read_text()
    pngs = sorted(p.name for p in run_dir.glob("*.png"))
    assert pngs == ["adaptive.png", "overview.png"]
    assert text.count("<img ") == len(pngs)
    summary = json.loads((run_dir / "summary.json").read_text())
    assert summary["warnings"] and all(w.split(":")[0] in text for w in summary["warnings"])
    assert "<td>mean_speed</td>" in text and "<td>m/s</td>" in text


def _chromium(browser: str, args: list[str], profile: str) -> subprocess.CompletedProcess:
    cmd = [browser, "--headless", "--no-sandbox", "--disable-gpu", "--disable-background-networking",
           "--disable-component-update", "--disable-sync", "--no-first-run", "--enable-logging=stderr", "--v=0",
           f"--user-data-dir={profile}", "--virtual-time-budget=5000", *args]
    return subprocess.run(cmd, capture_output=True, text=True, timeout=120, check=False)


def test_report_loads_in_a_headless_browser_with_every_image_decoded(run_dir, tmp_path):
    browser = _browser()
    if browser is None:
        pytest.skip("no Chromium found (looked for " + ", ".join(_BROWSERS) + "); install it, e.g. "
                    "`apt-get install chromium`, to test report.html in a real browser")
    report = run_dir / "report.html"
    n_img = report.read_text().count("<img ")
    with tempfile.TemporaryDirectory(dir=tmp_path) as profile:
        proc = _chromium(browser, ["--dump-dom", report.as_uri()], profile)
    dom = proc.stdout
    assert proc.returncode == 0, proc.stderr[-2000:]
    assert f'data-images="{n_img}"' in dom, dom[:500]
    assert 'data-images-ok="true"' in dom, "an image did not decode"
    assert "[images: ok]" in dom
    console = [ln for ln in proc.stderr.splitlines() if "Uncaught" in ln or "ERROR:CONSOLE" in ln
               or ":CONSOLE(" in ln]
    assert not console, console


def test_a_broken_image_is_detected_by_the_browser_check(tmp_path):
    """The in-page check must be able to fail: a truncated PNG is reported as broken."""
    browser = _browser()
    if browser is None:
        pytest.skip("no Chromium found (looked for " + ", ".join(_BROWSERS) + ")")
    bad = tmp_path / "broken.png"
    bad.write_bytes(_png(tmp_path / "good.png").read_bytes()[:40])
    page = tmp_path / "report.html"
    page.write_text(render_report(_summary(), [bad]))
    with tempfile.TemporaryDirectory(dir=tmp_path) as profile:
        proc = _chromium(browser, ["--dump-dom", page.as_uri()], profile)
    assert 'data-images-ok="false"' in proc.stdout
