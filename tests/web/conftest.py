"""Headless Chromium for the viewer tests (Debian's chromium + chromium-driver)."""

from __future__ import annotations

import shutil
import sys
import tempfile
from pathlib import Path

import pytest

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))  # tests/twin_fake.py
sys.path.insert(0, str(Path(__file__).resolve().parent))  # viewer_helpers.py

from viewer_helpers import CHROMEDRIVER, CHROMIUM, chromium_driver  # noqa: E402  (found through the path above)

SCREENSHOTS = Path(__file__).resolve().parents[2] / "artifacts" / "screenshots"


@pytest.fixture
def browser():
    if not (Path(CHROMIUM).exists() and Path(CHROMEDRIVER).exists()):
        pytest.skip(f"needs {CHROMIUM} and {CHROMEDRIVER}: apt-get install -y chromium chromium-driver")
    pytest.importorskip("selenium.webdriver", reason="needs selenium (pip install -e .[test])")
    profile = tempfile.mkdtemp(prefix="grasplook-chromium-")
    # a LAN-style name for the daemon on loopback: not a secure context (tests/web/test_xr.py)
    driver = chromium_driver(Path(profile), "--host-resolver-rules=MAP lan-cell.test 127.0.0.1")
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
