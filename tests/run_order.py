"""How `make test TEST_WORKERS=N` shares the suite between pytest-xdist workers, and in what order.

`make test` runs two workers where the machine has two CPUs or more (464 s against 695 s in one
process on this project's 2-vCPU machines), one process on one CPU; TEST_WORKERS=N sets it.

Modules go to the workers whole (a module's daemon fixture starts once, on one worker), except
the browser modules: Chromium draws on the CPU, and two of them at once on two cores ran four
to nine times slower than alone and timed out. They form one *lane*, run in sequence on one
worker while the others take the rest; when the lane is done, that worker takes modules too.
The lane goes first, then the other modules longest first (so the short ones fill in at the
end rather than one worker finishing a long module alone). One process keeps the file order.

A module's seconds come from tests/module_seconds.json (measured: scripts/test_module_seconds.py
on a run's JUnit XML); a module not listed there is guessed from its marks (a browser test
20 s, another slow one 5 s, any other 0.05 s). The tests inside a module keep their order.
"""

from __future__ import annotations

import json
from pathlib import Path

MEASURED = Path(__file__).with_name("module_seconds.json")
GUESS_S = {"browser": 20.0, "slow": 5.0}
OTHER_S = 0.05
BROWSER_LANE = "browser-lane"
# Every module with a `browser` test (tests/test_run_order.py checks that none is missing).
BROWSER_MODULES = frozenset({
    "tests/clients/test_viewer_compact.py", "tests/clients/test_viewer_layout.py", "tests/remote/test_remote_viewer.py",
    "tests/web/test_camera_mode.py", "tests/web/test_demo.py", "tests/web/test_viewer.py",
    "tests/web/test_viewer_daemon.py", "tests/web/test_xr.py",
})


def module_of(nodeid: str) -> str:
    return nodeid.split("::", 1)[0]


def scope_of(nodeid: str) -> str:
    """The unit of work a worker takes: the browser lane, or the test's module."""
    module = module_of(nodeid)
    return BROWSER_LANE if module in BROWSER_MODULES else module


def guess_s(item) -> float:
    for mark, seconds in GUESS_S.items():
        if item.get_closest_marker(mark) is not None:
            return seconds
    return OTHER_S


def measured_seconds(path: Path = MEASURED) -> dict[str, float]:
    try:
        return {str(k): float(v) for k, v in json.loads(path.read_text()).items()}
    except (OSError, ValueError, AttributeError):
        return {}   # no file, or not one of ours: every module guessed


def run_order(items: list, measured: dict[str, float] | None = None) -> list:
    """The browser lane's modules first (longest first), then the others, longest first."""
    measured = measured_seconds() if measured is None else measured
    modules: dict[str, list] = {}
    for item in items:
        modules.setdefault(module_of(item.nodeid), []).append(item)

    def key(module: str) -> tuple[bool, float]:
        seconds = measured[module] if module in measured else sum(guess_s(item) for item in modules[module])
        return module not in BROWSER_MODULES, -seconds

    return [item for module in sorted(modules, key=key) for item in modules[module]]


def make_scheduler(config, log):
    """pytest-xdist's scheduler for `--dist loadfile`, with the browser modules as one unit."""
    from xdist.scheduler import LoadScopeScheduling

    class Lanes(LoadScopeScheduling):
        def _split_scope(self, nodeid: str) -> str:
            return scope_of(nodeid)

    return Lanes(config, log)
