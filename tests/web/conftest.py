"""Headless Chromium for the viewer tests (Debian's chromium + chromium-driver)."""

from __future__ import annotations

import shutil
import sys
import tempfile
from pathlib import Path

import pytest

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))  # tests/twin_fake.py
sys.path.insert(0, str(Path(__file__).resolve().parent))  # viewer_helpers.py

from viewer_helpers import CHROMIUM, WINDOW_PX, niced_chromium  # noqa: E402  (found through the path above)

CHROMEDRIVER = "/usr/bin/chromedriver"
SCREENSHOTS = Path(__file__).resolve().parents[2] / "artifacts" / "screenshots"


@pytest.fixture
def browser():
    if not (Path(CHROMIUM).exists() and Path(CHROMEDRIVER).exists()):
        pytest.skip(f"needs {CHROMIUM} and {CHROMEDRIVER}: apt-get install -y chromium chromium-driver")
    webdriver = pytest.importorskip("selenium.webdriver", reason="needs selenium (pip install -e .[test])")
    from selenium.webdriver.chrome.service import Service

    profile = tempfile.mkdtemp(prefix="grasplook-chromium-")
    options = webdriver.ChromeOptions()
    options.binary_location = niced_chromium(Path(profile))
    for flag in ("--headless", "--no-sandbox", "--disable-gpu", "--disable-quic", "--no-first-run",
                 "--disable-background-networking", "--disable-component-update", "--disable-sync",
                 "--disable-dev-shm-usage",
                 # WebGL on the CPU (SwiftShader): Chromium no longer falls back to it silently.
                 "--enable-unsafe-swiftshader", "--use-angle=swiftshader",
                 "--window-size={},{}".format(*WINDOW_PX), f"--user-data-dir={profile}",
                 # a LAN-style name for the daemon on loopback: not a secure context (tests/web/test_xr.py)
                 "--host-resolver-rules=MAP lan-cell.test 127.0.0.1"):
        options.add_argument(flag)
    options.set_capability("goog:loggingPrefs", {"browser": "ALL"})
    driver = webdriver.Chrome(options=options, service=Service(CHROMEDRIVER))
    driver.set_page_load_timeout(30)
    try:
        yield driver
    finally:
        driver.quit()
        shutil.rmtree(profile, ignore_errors=True)


@pytest.fixture
def screenshot(browser):
    SCREENSHOTS.mkdir(parents=True, exist_ok=True)

    def take(name: str) -> Path:
        path = SCREENSHOTS / f"{name}.png"
        browser.save_screenshot(str(path))
        return path

    return take
