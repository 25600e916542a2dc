"""Helpers shared by the viewer tests."""

from __future__ import annotations

import os
import shutil
import time
from pathlib import Path

import numpy as np


def wait_for(driver, script: str, timeout_s: float = 15.0):
    """Poll ``return <script>`` until it is truthy; return its value."""
    deadline = time.monotonic() + timeout_s
    value = None
    while time.monotonic() < deadline:
        value = driver.execute_script(f"return {script};")
        if value:
            return value
        time.sleep(0.1)
    logs = driver.get_log("browser")
    raise AssertionError(f"timed out waiting for {script!r} (last value {value!r}); browser log: {logs}")


# The headless browsers' window. SwiftShader draws every pixel on the CPU at the twin's 50 Hz:
# at 1280x800 the viewer tests ran twice as long as at this size (tests/web/test_viewer.py: 34
# against 15 s), and starved whatever ran beside them.
WINDOW_PX = (960, 600)
# The arm covers ~0.4 % of a screenshot of the viewer's default view; an undrawn arm, none.
ARM_SHARE_MIN = 0.002


CHROMIUM = "/usr/bin/chromium"
CHROMEDRIVER = "/usr/bin/chromedriver"
# As root, Chromium gives its UI and GPU threads nice -8 itself (its "display" thread priority):
# SwiftShader's drawing then came before everything else on the machine, and beside it (`make
# test`'s other worker) the in-process safety tests' control loop went unscheduled for 50 ms.
# The browsers run without CAP_SYS_NICE, at the nice level below (inherited by their GPU and
# renderer processes). At 10 rather than 0 the browser tests beside the other worker took 425 s
# against ~150 s: they wait for frames, so the browser keeps an equal share.
CHROMIUM_NICE = 0


def niced_chromium(directory: Path) -> str:
    """A launcher for Chromium at CHROMIUM_NICE, unable to raise it, in *directory* (chromedriver's
    `binary_location`)."""
    launcher = Path(directory) / "chromium-niced"
    drop = "setpriv --bounding-set -sys_nice --inh-caps -sys_nice " \
        if os.geteuid() == 0 and shutil.which("setpriv") else ""
    launcher.write_text(f'#!/bin/sh\nexec {drop}nice -n {CHROMIUM_NICE} {CHROMIUM} "$@"\n')
    launcher.chmod(0o755)
    return str(launcher)


# Every test browser's flags: headless, nothing fetched from outside, WebGL on the CPU
# (SwiftShader: Chromium no longer falls back to it silently).
CHROMIUM_FLAGS = ("--headless", "--no-sandbox", "--disable-gpu", "--disable-quic", "--no-first-run",
                  "--disable-background-networking", "--disable-component-update", "--disable-sync",
                  "--disable-dev-shm-usage", "--enable-unsafe-swiftshader", "--use-angle=swiftshader")


def chromium_driver(profile: Path, *flags: str, window_px: tuple[int, int] | None = WINDOW_PX):
    """A chromedriver session on Chromium (niced_chromium) with its profile in *profile*, the
    browser's console log kept (``wait_for`` reports it), CHROMIUM_FLAGS and *flags*; the window
    *window_px*, or Chromium's default where None."""
    from selenium import webdriver
    from selenium.webdriver.chrome.service import Service

    options = webdriver.ChromeOptions()
    options.binary_location = niced_chromium(Path(profile))
    window = () if window_px is None else ("--window-size={},{}".format(*window_px),)
    for flag in (*CHROMIUM_FLAGS, *window, f"--user-data-dir={profile}", *flags):
        options.add_argument(flag)
    options.set_capability("goog:loggingPrefs", {"browser": "ALL"})
    return webdriver.Chrome(options=options, service=Service(CHROMEDRIVER))


def arm_share(png_path) -> float:
    """The share of a screenshot's pixels in the arm's orange (0xff8c1a, shaded)."""
    import cv2

    image = cv2.imread(str(png_path))  # BGR
    b, g, r = (image[:, :, i].astype(int) for i in range(3))
    return np.count_nonzero((r > 120) & (r - g > 40) & (g - b > 30) & (b < 110)) / (image.shape[0] * image.shape[1])


IWER = Path(__file__).resolve().parent / "vendor" / "iwer.min.js"
IWER_INSTALL = """
;(() => {
  const device = new IWER.XRDevice(IWER.metaQuest3);
  device.installRuntime({ forceInstall: true });
  device.stereoEnabled = true;
  window.xrDevice = device;
})();
"""


def inject_iwer(driver) -> None:
    """IWER's emulated Meta Quest 3 (forceInstall) in every page the driver loads from now on."""
    driver.execute_cdp_cmd("Page.addScriptToEvaluateOnNewDocument", {"source": IWER.read_text() + IWER_INSTALL})
