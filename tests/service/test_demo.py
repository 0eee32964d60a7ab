"""`make demo` end to end: the service started, the washout job run through HTTP, its
verdict, plot and report saved (service/demo.py), as a fresh clone's first command does."""

import subprocess
import sys


def test_the_demo_runs_the_washout_through_the_service_and_saves_its_report(tmp_path):
    out = tmp_path / "demo"
    proc = subprocess.run(
        [sys.executable, "-m", "service.demo", "--out", str(out), "--t-end", "2.0"],
        capture_output=True,
        text=True,
        timeout=240,
    )
    assert proc.returncode == 0, proc.stdout + proc.stderr
    said = proc.stdout + proc.stderr
    # at the demo's dx of 0.5 m the girder's bearings give way near t = 1.66 s: the report of a
    # released girder, with its cause among the figures, is what broke once (a text figure)
    assert "job successful" in said and "bearings gave way at t = 1.6" in said and "by sliding" in said
    page = (out / "report.html").read_text()
    assert "<td>release_cause</td><td class='num'>sliding</td>" in page
    assert (out / "washout_histories.png").stat().st_size > 1000
