"""Suite-wide settings, and guards against tests that leave something behind.

Perception's child processes (detector, mock renderers, mock video views) run in the normal
scheduling class here, not SCHED_IDLE: the suite must pass beside CPU-bound programs, and an
idle-class child beside them gets no CPU at all. tests/test_realtime.py checks the idle class
itself. Daemons the tests spawn inherit this through their environment.

Leaks fail the suite where they happen, not minutes later as a slow machine: once a test
module's fixtures are torn down, a test thread left under SCHED_FIFO, a changed child class (an
in-process daemon that did not put it back: every later perception child would run SCHED_IDLE
and starve beside CPU hogs), child processes or threads still alive fail that module's last
test, and are undone or ended so the rest of the run does not pay for them.

Property tests check behaviour, not speed (speed is measured in bench/): no per-example
deadline, which a loaded CI machine would trip at random.
"""

import os

import pytest
from hypothesis import settings

from grasplook.realtime import CHILD_CLASS_ENV
from tests import run_order
from tests.leaks import Leaks

os.environ[CHILD_CLASS_ENV] = "normal"

settings.register_profile("grasplook", deadline=None)
settings.load_profile("grasplook")

_LEAKS = Leaks()


@pytest.hookimpl(wrapper=True)
def pytest_runtest_teardown(item, nextitem):
    result = yield  # the test's fixtures (and, at a module's end, the module's) are torn down
    if nextitem is not None and nextitem.module is item.module:
        return result  # a module-scoped daemon may still be running
    problems = []
    if os.environ.get(CHILD_CLASS_ENV) != "normal":
        problems.append(f"{CHILD_CLASS_ENV} is {os.environ.get(CHILD_CLASS_ENV)!r} after the test (was 'normal'): "
                        "something set the child class and did not put it back")
        os.environ[CHILD_CLASS_ENV] = "normal"
    if hasattr(os, "sched_getscheduler") and os.sched_getscheduler(0) != os.SCHED_OTHER:
        # an in-process daemon (tests/safety/conftest.py) raised this thread to SCHED_FIFO and did
        # not put it back: every later test here would run real-time
        problems.append(f"the test thread's scheduling policy is {os.sched_getscheduler(0)} after the test "
                        "(was SCHED_OTHER): something raised it and did not put it back")
        os.sched_setscheduler(0, os.SCHED_OTHER, os.sched_param(0))
    problems.extend(_LEAKS.check_and_end())
    if problems:
        pytest.fail("left behind: " + "; ".join(problems), pytrace=False)
    return result



@pytest.hookimpl(trylast=True)
def pytest_collection_modifyitems(config, items):
    if os.environ.get("PYTEST_XDIST_WORKER"):  # `make test TEST_WORKERS=N`: tests/run_order.py
        items[:] = run_order.run_order(items)


@pytest.hookimpl(optionalhook=True)
def pytest_xdist_make_scheduler(config, log):
    if config.getoption("dist") == "loadfile":  # `make test`: the browser modules in one lane
        return run_order.make_scheduler(config, log)
    return None
