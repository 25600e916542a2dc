"""grasplook.runner.stop_child: SIGTERM, a bounded wait, then SIGKILL."""

import signal
import subprocess
import sys

from grasplook.runner import stop_child


def test_a_child_that_ends_on_sigterm_gives_its_status():
    child = subprocess.Popen([sys.executable, "-c", "import time; time.sleep(30)"])
    assert stop_child(child, 10.0) == -signal.SIGTERM


def test_a_child_that_ignores_sigterm_is_killed_after_the_wait():
    child = subprocess.Popen([sys.executable, "-c", "import signal, sys, time; signal.signal(signal.SIGTERM, "
                              "signal.SIG_IGN); print('ready', flush=True); time.sleep(30)"], stdout=subprocess.PIPE)
    assert child.stdout.readline().strip() == b"ready"
    assert stop_child(child, 0.3) == -signal.SIGKILL
    child.stdout.close()


def test_nothing_to_stop():
    assert stop_child(None) is None
    done = subprocess.Popen([sys.executable, "-c", "raise SystemExit(3)"])
    done.wait()
    assert stop_child(done) == 3
