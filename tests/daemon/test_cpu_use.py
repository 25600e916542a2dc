"""/health's per-process CPU use: a busy child shows as busy, an idle parent as idle."""

import subprocess
import sys
import time

from grasplook.daemon.cpu_use import CpuUse


def test_a_busy_child_is_listed_with_its_cpu_share():
    hog = subprocess.Popen([sys.executable, "-c", "import time\nt = time.monotonic()\n"
                            "while time.monotonic() - t < 5: pass"])
    try:
        use = CpuUse()
        first = use.status()
        assert first["available"] and hog.pid in [c["pid"] for c in first["children"]]
        time.sleep(1.0)
        second = use.status()
        child = next(c for c in second["children"] if c["pid"] == hog.pid)
        assert child["cpu_percent"] > 20.0, second  # a whole CPU, less what a loaded machine takes
        assert second["daemon"]["cpu_percent"] < child["cpu_percent"]
        assert second["interval_s"] >= 0.9
        assert use.status() is second  # asked again at once: the same figures, no new reading
    finally:
        hog.kill()
        hog.wait()
