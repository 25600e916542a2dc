"""The suite's leak guard (tests/leaks.py) finds what a test module left running and ends it."""

import subprocess
import sys
import threading

import pytest

from tests.leaks import Leaks


@pytest.mark.skipif(not sys.platform.startswith("linux"), reason="reads /proc")
def test_a_left_child_is_reported_and_killed():
    child = subprocess.Popen([sys.executable, "-c", "import time; time.sleep(60)"])
    problems = Leaks(grace_s=0.2).check_and_end()
    assert len(problems) == 1 and f"child processes {child.pid}" in problems[0]
    assert child.wait(5) < 0  # killed


def test_a_left_thread_is_reported_by_name():
    stop = threading.Event()
    thread = threading.Thread(target=stop.wait, name="left-behind", daemon=True)
    thread.start()
    try:
        assert Leaks(grace_s=0.2).check_and_end() == ["threads left-behind"]
    finally:
        stop.set()
        thread.join()
    assert Leaks(grace_s=0.2).check_and_end() == []
