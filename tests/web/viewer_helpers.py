"""Helpers shared by the viewer tests."""

from __future__ import annotations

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


def arm_pixels(png_path) -> int:
    """Pixels of the arm's orange (0xff8c1a, shaded) in a screenshot."""
    import cv2

    image = cv2.imread(str(png_path))  # BGR
    b, g, r = (image[:, :, i].astype(int) for i in range(3))
    return int(np.count_nonzero((r > 120) & (r - g > 40) & (g - b > 30) & (b < 110)))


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
