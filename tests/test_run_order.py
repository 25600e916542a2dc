"""The suite's module order (tests/run_order.py) and the measured seconds behind it
(scripts/test_module_seconds.py)."""

import subprocess
import sys
from pathlib import Path

import pytest

from tests import run_order

ROOT = Path(__file__).resolve().parent.parent


class Item:
    def __init__(self, nodeid: str, *marks: str) -> None:
        self.nodeid, self.marks = nodeid, marks

    def get_closest_marker(self, name: str):
        return name if name in self.marks else None


def test_the_browser_lane_first_then_the_longest_module_each_module_in_its_order(monkeypatch):
    monkeypatch.setattr(run_order, "BROWSER_MODULES", frozenset({"tests/web/x.py", "tests/web/y.py"}))
    items = [Item("tests/a.py::one"), Item("tests/a.py::two"), Item("tests/b.py::one", "slow"),
             Item("tests/c.py::one"), Item("tests/d.py::one", "slow"), Item("tests/d.py::two"),
             Item("tests/web/x.py::one", "browser"), Item("tests/web/y.py::one", "browser")]
    order = run_order.run_order(items, measured={"tests/c.py": 30.0, "tests/a.py": 1.0, "tests/web/y.py": 40.0})
    assert [item.nodeid for item in order] == ["tests/web/y.py::one", "tests/web/x.py::one",  # the lane: 40, 20 s
                                               "tests/c.py::one",                      # measured 30 s
                                               "tests/d.py::one", "tests/d.py::two",   # guessed 5.05 s
                                               "tests/b.py::one",                      # guessed 5 s
                                               "tests/a.py::one", "tests/a.py::two"]   # measured 1 s
    assert sorted(map(id, order)) == sorted(map(id, items))                            # nothing lost or doubled
    assert {run_order.scope_of(item.nodeid) for item in order} == {run_order.BROWSER_LANE, "tests/a.py",
                                                                   "tests/b.py", "tests/c.py", "tests/d.py"}


def test_every_browser_module_is_in_the_lane(request):
    browser = {run_order.module_of(item.nodeid) for item in request.session.items
               if item.get_closest_marker("browser") is not None}
    if not browser:
        pytest.skip("no browser test collected in this run")
    missing = browser - run_order.BROWSER_MODULES
    assert not missing, f"add to tests/run_order.py BROWSER_MODULES: {missing}"


def test_a_missing_or_foreign_seconds_file_means_every_module_is_guessed(tmp_path):
    assert run_order.measured_seconds(tmp_path / "none.json") == {}
    (tmp_path / "list.json").write_text("[1, 2]")
    assert run_order.measured_seconds(tmp_path / "list.json") == {}


def test_module_seconds_from_junit(tmp_path):
    junit = tmp_path / "junit.xml"
    junit.write_text('<testsuites><testsuite name="pytest">'
                     '<testcase classname="tests.test_run_order" name="a" time="1.2"/>'
                     '<testcase classname="tests.test_run_order" name="b" time="2.0"/>'
                     '<testcase classname="tests.twin.test_token_bucket" name="c" time="0.5"/>'
                     '<testcase classname="tests.nowhere" name="d" time="9"/>'
                     '</testsuite></testsuites>')
    out = tmp_path / "seconds.json"
    done = subprocess.run([sys.executable, str(ROOT / "scripts" / "test_module_seconds.py"), str(junit),
                           "--out", str(out)], capture_output=True, text=True)
    assert done.returncode == 0, done.stderr
    assert run_order.measured_seconds(out) == {"tests/test_run_order.py": 3.2, "tests/twin/test_token_bucket.py": 0.5}
    junit.write_text("<testsuites")
    broken = subprocess.run([sys.executable, str(ROOT / "scripts" / "test_module_seconds.py"), str(junit)],
                            capture_output=True, text=True)
    assert broken.returncode == 2 and str(junit) in broken.stderr


def test_every_measured_module_still_exists():
    gone = [module for module in run_order.measured_seconds() if not (ROOT / module).is_file()]
    assert not gone, f"in tests/module_seconds.json, not in tests/ (refresh: scripts/test_module_seconds.py): {gone}"
