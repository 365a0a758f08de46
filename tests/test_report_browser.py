"""The demo report in a real browser: headless Chromium loads the HTML page at 1280 px and
checks every section and figure, no broken image and no horizontal overflow; it also takes a
full-page screenshot.

CI installs Chromium (``.ci/run``: ``apt-get install chromium``), so the tests run there; on a
machine without it they skip with the reason.  ``CHROMIUM=/path/to/binary`` picks the browser and
``PATROL_SCREENSHOTS=DIR`` keeps the screenshot there for a human look.
"""

from __future__ import annotations

import html
import json
import os
import re
import shutil
import subprocess
from pathlib import Path

import pytest

from patrol_env.cli import main as cli_main
from tests.test_report import FIGURES  # one list of the report's figures

#: the report is built and loaded in a real browser: tens of seconds
pytestmark = pytest.mark.slow

WIDTH = 1280

FLAGS = (
    "--headless",
    "--no-sandbox",
    "--disable-gpu",
    "--disable-quic",
    "--no-first-run",
    "--disable-background-networking",
    "--disable-component-update",
    "--disable-sync",
    "--hide-scrollbars",
    "--mute-audio",
)
#: runs once the page has loaded; writes what it measured into <html data-probe="...">
PROBE = """<script>
window.addEventListener('load', function () {
  var root = document.documentElement, imgs = Array.prototype.slice.call(document.images);
  var wide = Array.prototype.slice.call(document.querySelectorAll('body *')).filter(
    function (e) { return e.getBoundingClientRect().right > root.clientWidth + 0.5; });
  var scrolling = Array.prototype.slice.call(document.querySelectorAll('.scroll')).filter(
    function (e) { return e.scrollWidth > e.clientWidth; });
  root.setAttribute('data-probe', JSON.stringify({
    scrollWidth: root.scrollWidth, clientWidth: root.clientWidth,
    scrollHeight: root.scrollHeight,
    images: imgs.length,
    broken: imgs.filter(function (i) { return !(i.complete && i.naturalWidth > 0); })
                .map(function (i) { return i.alt; }),
    sections: Array.prototype.slice.call(document.querySelectorAll('section[id]'))
                .map(function (s) { return s.id; }),
    figures: Array.prototype.slice.call(document.querySelectorAll('figure[id]'))
                .map(function (f) { return f.id; }),
    captions: Array.prototype.slice.call(document.querySelectorAll('figure figcaption'))
                .map(function (c) { return c.textContent.length; }),
    wide: wide.slice(0, 5).map(function (e) { return e.tagName + ' ' + e.className; }),
    scrollingTables: scrolling.length}));
});
</script>"""


def _chromium() -> str | None:
    for name in (os.environ.get("CHROMIUM"), "chromium", "chromium-browser", "google-chrome"):
        if name and shutil.which(name):
            return shutil.which(name)
    return None


@pytest.fixture(scope="module")
def browser():
    exe = _chromium()
    if exe is None:
        pytest.skip("Chromium is not installed (optional; e.g. apt-get install chromium)")
    return exe


@pytest.fixture(scope="module")
def demo_page(tmp_path_factory):
    """The README's demo report (one seed to stay fast), plus a copy with the probe."""
    out = tmp_path_factory.mktemp("demo")
    assert cli_main(["demo", "--out", str(out), "--seeds", "1", "--quiet"]) == 0
    page = (out / "report.html").read_text()
    assert page.count("</body>") == 1
    probe = out / "probe.html"
    probe.write_text(page.replace("</body>", PROBE + "</body>"))
    return out, probe


def _run(exe: str, profile: Path, *args: str) -> subprocess.CompletedProcess:
    return subprocess.run(
        [exe, *FLAGS, f"--user-data-dir={profile}", *args],
        capture_output=True,
        text=True,
        timeout=180,
    )


def _measure(exe: str, page: Path, profile: Path) -> dict:
    proc = _run(
        exe,
        profile,
        f"--window-size={WIDTH},900",
        "--virtual-time-budget=10000",
        "--dump-dom",
        page.as_uri(),
    )
    m = re.search(r'data-probe="([^"]*)"', proc.stdout)
    assert m, f"no probe in the DOM (exit {proc.returncode}): {proc.stderr[-2000:]}"
    return json.loads(html.unescape(m.group(1)))


@pytest.fixture(scope="module")
def measured(browser, demo_page, tmp_path_factory):
    _, probe = demo_page
    return _measure(browser, probe, tmp_path_factory.mktemp("chromium-profile"))


@pytest.mark.slow
def test_the_probe_sees_overflow_and_broken_images(browser, tmp_path):
    """Control: a 2000 px wide block and an undecodable image are reported."""
    page = tmp_path / "bad.html"
    page.write_text(
        "<!DOCTYPE html><html><body><div style='width:2000px'>wide</div>"
        "<img alt='bad' src='data:image/png;base64,AAAA'/>" + PROBE + "</body></html>"
    )
    got = _measure(browser, page, tmp_path / "profile")
    assert got["scrollWidth"] > got["clientWidth"] and got["wide"]
    assert got["broken"] == ["bad"]


@pytest.mark.slow
def test_every_section_and_figure_is_on_the_page(measured):
    """Setup and results sections; the eight figures, each with a real caption."""
    assert measured["sections"][:2] == ["setup", "results"]
    assert measured["figures"] == [f"fig-{name}" for name in FIGURES]
    assert len(measured["captions"]) == len(FIGURES) and min(measured["captions"]) > 150


@pytest.mark.slow
def test_no_broken_image(measured):
    """Every embedded figure decodes (complete, with a natural width)."""
    assert measured["images"] == len(FIGURES) and measured["broken"] == []


@pytest.mark.slow
def test_no_horizontal_overflow_at_1280_px(measured):
    """Nothing is wider than a 1280 px window, and no table needs its own scroll bar."""
    assert measured["clientWidth"] <= WIDTH
    assert measured["scrollWidth"] <= measured["clientWidth"], measured["wide"]
    assert measured["wide"] == [] and measured["scrollingTables"] == 0


@pytest.mark.slow
def test_full_page_screenshot(browser, demo_page, measured, tmp_path):
    """A full-page screenshot at 1280 px is a real image (kept in $PATROL_SCREENSHOTS)."""
    from PIL import Image

    _, probe = demo_page
    height = min(16000, int(measured["scrollHeight"]) + 20)
    shot = tmp_path / "report.png"
    proc = _run(
        browser,
        tmp_path / "profile",
        f"--window-size={WIDTH},{height}",
        "--virtual-time-budget=10000",
        f"--screenshot={shot}",
        probe.as_uri(),
    )
    assert shot.is_file(), proc.stderr[-2000:]
    with Image.open(shot) as im:
        assert im.size == (WIDTH, height)
        colours = im.convert("RGB").resize((64, 256)).getcolors(64 * 256)
        assert colours is not None and len(colours) > 50  # figures, not a blank page
    keep = os.environ.get("PATROL_SCREENSHOTS")
    if keep:
        Path(keep).mkdir(parents=True, exist_ok=True)
        shutil.copy(shot, Path(keep) / "report.png")
