"""The interactive HTML view, opened in a real browser (headless Chromium from Debian's
packages): the page draws, logs no error, and its screenshot is not blank."""

from __future__ import annotations

import re
import shutil
import subprocess
from pathlib import Path

import matplotlib.image as mpimg
import numpy as np
import pytest

from uavjax import scenarios, view3d

ROOT = Path(__file__).resolve().parents[1]
FLAGS = ["--headless", "--no-sandbox", "--disable-gpu", "--disable-quic", "--no-first-run",
         "--disable-background-networking", "--disable-component-update", "--disable-sync",
         # WebGL in software (SwiftShader) for the 3-D scene on a machine without a GPU; the
         # page is our own file, so its lower isolation is acceptable here.
         "--enable-unsafe-swiftshader"]


def chromium() -> str:
    exe = shutil.which("chromium") or shutil.which("chromium-browser")
    assert exe, "chromium is not installed (apt-get install -y chromium); CI installs it"
    return exe


def open_in_browser(html: Path, tmp: Path, screenshot: Path | None = None) -> str:
    """Load ``html`` headless (optionally taking a screenshot); return the console log."""
    cmd = [chromium(), *FLAGS, f"--user-data-dir={tmp / 'profile'}", "--window-size=1500,900",
           "--virtual-time-budget=20000", "--enable-logging=stderr", "--v=0"]
    if screenshot is not None:
        cmd.append(f"--screenshot={screenshot}")
    else:
        cmd.append("--dump-dom")
    out = subprocess.run([*cmd, html.resolve().as_uri()], capture_output=True, text=True, timeout=120)
    return out.stderr + out.stdout


def console(log: str) -> list[str]:
    return re.findall(r':CONSOLE[^\]]*\] "(.*?)", source:', log)


@pytest.fixture(scope="module")
def page(tmp_path_factory):
    tmp = tmp_path_factory.mktemp("view")
    sc = scenarios.load(ROOT / "examples" / "jacksboro_geo.toml")
    t = np.linspace(0, 1, sc.n_waypoints)[:, None]
    p = np.asarray(sc.start) + (np.asarray(sc.end) - np.asarray(sc.start)) * t
    p[1:-1, 2] = 1.4
    front = np.c_[np.linspace(1.05, 1.3, 8), np.linspace(0.9, 0.4, 8)]
    html = Path(view3d.write_html(tmp / "view.html", sc, p, objectives=front, chosen=2))
    return tmp, html


def test_html_is_self_contained(page):
    _, html = page
    text = html.read_text(encoding="utf-8")
    assert len(text) > 3_000_000 and "plotly.js v" in text  # the library is in the file
    assert not re.search(r"<script[^>]+src=\"https?:", text)  # nothing fetched
    assert "chosen path" in text and "no-fly zone 0" in text and "no-fly polygon 2" in text


def test_page_draws_in_chromium_without_errors(page):
    tmp, html = page
    shot = tmp / "shot.png"
    log = open_in_browser(html, tmp, shot)
    msgs = console(log)
    status = [m for m in msgs if m.startswith("uavjax-status")]
    assert status and status[-1] == "uavjax-status drawn=1 errors=0", msgs
    assert not [m for m in msgs if re.search(r"Uncaught|TypeError|ReferenceError", m)], msgs
    img = mpimg.imread(shot)[..., :3]
    assert img.shape[0] >= 800 and img.shape[1] >= 1400
    # Not blank: many pixels differ from white, in many colours (terrain, zones, axes).
    non_white = np.mean(np.any(img < 0.95, axis=-1))
    colours = np.unique((img * 31).astype(np.uint8).reshape(-1, 3), axis=0).shape[0]
    assert non_white > 0.25 and colours > 200, (non_white, colours)


def test_the_error_check_has_teeth(tmp_path):
    # The page's own error recorder, on a page whose script fails, must report the failure.
    broken = tmp_path / "broken.html"
    broken.write_text("<html><head>" + view3d._HEALTH + "</head><body><div id='x'></div>"
                      "<script>noSuchFunction();</script></body></html>", encoding="utf-8")
    log = open_in_browser(broken, tmp_path)
    assert 'data-uavjax-errors="noSuchFunction' in log or "data-uavjax-errors=\"Uncaught ReferenceError" in log, log[-2000:]


def test_the_page_of_an_uncertified_path_says_so():
    """A --force'd path: every exported file and the clearance PNG warned, the page did not."""
    from test_polish import kinked

    from uavjax import problem

    sc1 = scenarios.get("scenario1")
    good, low = kinked(sc1), kinked(sc1, low=True)
    assert bool(problem.certify(good, sc1).certified) and not bool(problem.certify(low, sc1).certified)
    title = view3d.figure(sc1, good, n=8).layout.title.text
    assert "NOT CERTIFIED" not in title and title.endswith("planned path")
    title = view3d.figure(sc1, low, n=8).layout.title.text
    assert title.startswith("<span style='color:") and "<b>NOT CERTIFIED</b><br>terrain: clearance short" in title
    assert all(len(line) <= 110 for line in title.split("<br>")[1:-1])  # one line each: no wrap
