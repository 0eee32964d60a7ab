"""The one-page HTML report of a run (engine/report.py, `isph report`): it says what the
run's own figures, quality and stage times say, embeds every plot, and tells a failed run."""

from __future__ import annotations

import base64
import html
import re
import subprocess
import sys
from html.parser import HTMLParser

import pytest

from engine import build_preset, run
from engine.body_figures import body_figures, describe
from engine.estimate import estimate
from engine.plots import available_plots
from engine.results import open_store
from engine.run_quality import describe as describe_quality
from engine.run_quality import run_quality


class _Page(HTMLParser):
    """The page's text by element class, its images and its headings."""

    def __init__(self) -> None:
        super().__init__()
        self.images: list[dict] = []
        self.by_class: dict[str, list[str]] = {}
        self.headings: list[str] = []
        self._open: list[tuple[str, str | None]] = []

    def handle_starttag(self, tag, attrs):
        attrs = dict(attrs)
        if tag == "img":
            self.images.append(attrs)
            return
        if tag != "br":
            self._open.append((tag, attrs.get("class")))
            if attrs.get("class"):
                self.by_class.setdefault(attrs["class"], []).append("")
            if tag in ("h1", "h2", "h3"):
                self.headings.append("")

    def handle_endtag(self, tag):
        if tag not in ("img", "br") and self._open:
            self._open.pop()

    def handle_data(self, data):
        for _tag, cls in self._open:
            if cls:
                self.by_class[cls][-1] += data
        if self._open and self._open[-1][0] in ("h1", "h2", "h3"):
            self.headings[-1] += data


def _parse(text: str) -> _Page:
    page = _Page()
    page.feed(text)
    return page


@pytest.fixture(scope="module")
def washout_run(tmp_path_factory):
    out = tmp_path_factory.mktemp("report") / "washout"
    scene = build_preset("bridge_washout", dx=0.5, girder="bearing", t_end=0.3)
    summary = run(scene, out=out)
    assert summary.status == "complete", summary.error
    return scene, out


def test_the_report_says_what_the_runs_figures_quality_and_costs_say(washout_run):
    scene, out = washout_run
    done = subprocess.run(
        [sys.executable, "-m", "engine.cli", "report", str(out)], capture_output=True, text=True, timeout=300
    )
    assert done.returncode == 0, done.stderr
    assert done.stdout.strip() == f"report: {out / 'report.html'}"
    text = (out / "report.html").read_text(encoding="utf-8")
    page = _parse(text)
    root = open_store(out / "results.zarr")

    assert page.headings[0] == "bridge_washout (2D): complete"
    figures = body_figures(root)["girder"]
    # at dx 0.5 m its particles weigh 1.22 times its shape: the line gives the shape's verdict too
    assert figures["shape_weight"]["weight_ratio"] == pytest.approx(1.22, abs=0.01)
    assert page.by_class["verdict"] == [describe("girder", figures, 2, t_end=0.3)]
    # the girder at dx 0.5 is heavier than its shape: the estimate's warning is on the page
    assert [w for w in estimate(scene).warnings if w.startswith("bodies[0] (girder)")] == [
        w for w in page.by_class["warning"] if w.startswith("bodies[0] (girder)")
    ]
    assert describe_quality(run_quality(root)) in text
    # every stage the run timed, with its seconds
    for stage, seconds in root.attrs["stage_seconds"].items():
        assert re.search(rf"<td>{stage}</td><td class='num'>{seconds:.3g}</td>", text), stage
    # every plot the run can give, embedded as a PNG
    assert sorted(i["alt"] for i in page.images) == sorted(available_plots(out))
    for image in page.images:
        assert (
            base64.b64decode(image["src"].removeprefix("data:image/png;base64,"))[:8] == b"\x89PNG\r\n\x1a\n"
        )
    # the scene, as run, to run again
    assert '"name": "bridge_washout"' in html.unescape(text)


def test_the_report_of_a_failed_run_gives_its_error_and_the_rows_before_it(tmp_path):
    from engine.report import write_report

    out = tmp_path / "failed"
    summary = run(build_preset("dam_break", dx=0.146 / 10, t_end=0.3, dt=0.01), out=out)
    assert summary.status == "failed"
    page = _parse(write_report(out).read_text(encoding="utf-8"))
    assert page.headings[0] == "dam_break (2D): failed"
    (failure,) = page.by_class["failed"]
    assert summary.error in failure and "kept and reported below" in failure


def test_report_of_a_directory_without_a_run_is_refused_naming_it(tmp_path):
    done = subprocess.run(
        [sys.executable, "-m", "engine.cli", "report", str(tmp_path)],
        capture_output=True,
        text=True,
        timeout=60,
    )
    assert (
        done.returncode == 2
        and done.stderr.startswith("error: directory: ")
        and "Traceback" not in done.stderr
    )
