"""report.html in a real browser: headless Chromium driven by Selenium.

The page must load from disk without console errors or network requests, draw the 3-D
scene, and move the kite when the time slider moves. Skipped only where Chromium and
its driver are not installed (``.ci/run`` installs Debian's ``chromium`` and
``chromium-driver``).
"""

from __future__ import annotations

import shutil
import tempfile

import pytest

import laksa_ocp as lk
from laksa_ocp.report import write_report

CHROMIUM = shutil.which("chromium") or shutil.which("chromium-browser")
CHROMEDRIVER = shutil.which("chromedriver")

pytestmark = pytest.mark.skipif(
    CHROMIUM is None or CHROMEDRIVER is None,
    reason="no Chromium here: install Debian's chromium and chromium-driver (.ci/run does)",
)


@pytest.fixture(scope="module")
def report_file(tmp_path_factory):
    prob = lk.load_problem("kite_surf/pull_up")
    traj = prob.simulate(end=6.0)  # the kite moves up and sideways in the pull-up
    path = tmp_path_factory.mktemp("report") / "report.html"
    return write_report(path, traj, {"problem": prob.name, "status": traj.status}, panels=prob.plots)


@pytest.fixture(scope="module")
def browser():
    webdriver = pytest.importorskip("selenium.webdriver")
    from selenium.webdriver.chrome.service import Service

    opts = webdriver.ChromeOptions()
    opts.binary_location = CHROMIUM
    profile = tempfile.mkdtemp(prefix="chromium-profile-")
    for flag in (
        "--headless=new",
        "--no-sandbox",
        "--disable-gpu",
        "--disable-quic",
        "--no-first-run",
        "--disable-background-networking",
        "--disable-component-update",
        "--disable-sync",
        "--disable-dev-shm-usage",
        "--window-size=1300,1000",
        f"--user-data-dir={profile}",
    ):
        opts.add_argument(flag)
    opts.set_capability("goog:loggingPrefs", {"browser": "ALL"})
    driver = webdriver.Chrome(service=Service(CHROMEDRIVER), options=opts)
    driver.set_page_load_timeout(60)
    yield driver
    driver.quit()
    shutil.rmtree(profile, ignore_errors=True)


def _canvas_signature(driver) -> tuple[int, int]:
    """(pixels drawn, a checksum of the pixels) of the scene canvas."""
    return tuple(
        driver.execute_script(
            """
            const c = document.getElementById('scene');
            const d = c.getContext('2d').getImageData(0, 0, c.width, c.height).data;
            let n = 0, h = 0;
            for (let i = 0; i < d.length; i += 4) {
              if (d[i + 3] > 0) { n++; h = (h * 31 + d[i] + 7 * d[i + 1] + 13 * d[i + 2]) % 1000000007; }
            }
            return [n, h];
            """
        )
    )


def test_report_loads_draws_and_follows_the_slider(browser, report_file):
    from selenium.webdriver.common.by import By
    from selenium.webdriver.common.keys import Keys
    from selenium.webdriver.support.ui import WebDriverWait

    browser.get(report_file.resolve().as_uri())
    WebDriverWait(browser, 30).until(lambda d: d.execute_script("return !!window.laksaReport"))

    severe = [e for e in browser.get_log("browser") if e["level"] == "SEVERE"]
    assert severe == [], severe
    # self-contained: nothing was fetched
    assert browser.execute_script("return performance.getEntriesByType('resource').length") == 0

    n_parts = browser.execute_script("return window.laksaReport.stats.drawnParts")
    assert n_parts == 7  # wing, 3 lines, 2 trailing lines, bar
    drawn0, sum0 = _canvas_signature(browser)
    canvas_px = browser.execute_script(
        "const c = document.getElementById('scene'); return c.width * c.height"
    )
    assert drawn0 > 0.002 * canvas_px  # the scene put ink on the canvas
    assert browser.execute_script("return window.laksaReport.charts()") >= 1

    n_frames = browser.execute_script("return window.laksaReport.nFrames")
    x0, y0 = browser.execute_script("return window.laksaReport.stats.partCentres.wing")
    bar0 = browser.execute_script("return window.laksaReport.stats.partCentres['control bar']")
    label0 = browser.find_element(By.ID, "time").text

    slider = browser.find_element(By.ID, "slider")
    slider.click()
    slider.send_keys(Keys.END)  # the user drags the slider to the end
    WebDriverWait(browser, 10).until(
        lambda d: d.execute_script("return window.laksaReport.frame") == n_frames - 1
    )

    x1, y1 = browser.execute_script("return window.laksaReport.stats.partCentres.wing")
    # the pull-up moves the kite several metres: many pixels on screen; the drawn wing
    # stays on the kite's centre of mass (within a span: a few tens of pixels)
    assert ((x1 - x0) ** 2 + (y1 - y0) ** 2) ** 0.5 > 5.0
    fx, fy = browser.execute_script("return window.laksaReport.stats.focusScreen")
    assert ((x1 - fx) ** 2 + (y1 - fy) ** 2) ** 0.5 < 40.0
    # the bar is drawn where the bar is at the last sample (it moves with the power ratio)
    assert browser.execute_script("return window.laksaReport.stats.partCentres['control bar']") != bar0
    assert browser.find_element(By.ID, "time").text != label0
    assert _canvas_signature(browser)[1] != sum0
    severe = [e for e in browser.get_log("browser") if e["level"] == "SEVERE"]
    assert severe == [], severe


def test_play_button_advances_time(browser, report_file):
    from selenium.webdriver.common.by import By
    from selenium.webdriver.support.ui import WebDriverWait

    browser.get(report_file.resolve().as_uri())
    WebDriverWait(browser, 30).until(lambda d: d.execute_script("return !!window.laksaReport"))
    assert browser.execute_script("return window.laksaReport.frame") == 0
    browser.find_element(By.ID, "play").click()
    WebDriverWait(browser, 20).until(lambda d: d.execute_script("return window.laksaReport.frame") > 0)
    assert [e for e in browser.get_log("browser") if e["level"] == "SEVERE"] == []
