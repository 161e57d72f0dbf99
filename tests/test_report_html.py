"""`jaxff design --html` (issue 20): report.md embeds its figures; report.html is one
self-contained file whose interactive 3-D figures plotly draws in a headless browser."""

import os
import re
import shutil
import subprocess

import pytest

from jaxff._cli import main

CHROMIUM = shutil.which("chromium") or shutil.which("chromium-browser")
_SCRIPT = re.compile(r"<script\b.*?</script>", re.S | re.I)


@pytest.fixture(scope="module")
def report(tmp_path_factory):
    pytest.importorskip("plotly", reason="report.html needs the [report] extra (plotly)")
    out = tmp_path_factory.mktemp("html") / "design"
    assert main(["design", "--samples", "60", "--html", "--out", str(out)]) == 0
    return out


def test_report_md_embeds_every_figure(report):
    md = (report / "report.md").read_text()
    embedded = re.findall(r"^!\[([^\n]+)\]\(([^)\s]+\.png)\)$", md, re.M)
    pngs = sorted(p for p in os.listdir(report) if p.endswith(".png"))
    assert sorted(src for _, src in embedded) == pngs and len(pngs) == 5  # ISF: 5 figures
    assert all(len(caption) > 10 for caption, _ in embedded)


def test_report_html_is_self_contained(report):
    html = (report / "report.html").read_text()
    # nothing fetched from elsewhere: no external script, stylesheet or image
    assert not re.search(r"<(script|link|img)[^>]+(src|href)=\"(https?:)?//", html)
    assert html.count('<img src="data:image/png;base64,') == 5
    assert "Plotly.newPlot" in html and html.count('class="plotly-graph-div"') == 2
    # the rendered classes below are not in the file's markup before plotly.js runs
    assert 'class="gl-container"' not in _SCRIPT.sub("", html)


@pytest.mark.skipif(CHROMIUM is None, reason="chromium is not installed (apt-get install chromium)")
def test_report_html_renders_in_headless_chromium(report, tmp_path):
    dom = subprocess.run(
        [
            CHROMIUM,
            "--headless",
            "--no-sandbox",
            "--disable-gpu",
            "--disable-background-networking",
            "--disable-component-update",
            "--disable-sync",
            "--no-first-run",
            f"--user-data-dir={tmp_path / 'profile'}",
            "--virtual-time-budget=10000",
            "--dump-dom",
            (report / "report.html").as_uri(),
        ],
        capture_output=True,
        text=True,
        timeout=120,
        check=True,
    ).stdout
    drawn = _SCRIPT.sub("", dom)  # plotly.js's own source names these classes too
    # plotly drew both figures: its plot container and a WebGL scene with its canvas each
    assert drawn.count('class="plot-container plotly"') == 2
    assert drawn.count('class="gl-container"') == 2
    assert len(re.findall(r'<div id="scene"', drawn)) == 2
    assert "<table>" in drawn and "ISF formation at L1" in drawn
