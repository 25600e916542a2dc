"""`grasplook doctor --config <the mock cell's config>` as a lab runs it: a process of its own
against `serve --mock`'s devices (running in this test's event loop); text and --json agree."""

from __future__ import annotations

import asyncio
import json
import sys
import time

import pytest

from tests.doctor.mock_cell import to_toml

pytestmark = pytest.mark.timeout(90)


async def doctor(config_path, *args) -> tuple[int, str, float]:
    started = time.monotonic()
    proc = await asyncio.create_subprocess_exec(
        sys.executable, "-m", "grasplook", "doctor", "--config", str(config_path), "--listen-s", "0.5", *args,
        stdout=asyncio.subprocess.PIPE, stderr=asyncio.subprocess.PIPE)
    stdout, stderr = await asyncio.wait_for(proc.communicate(), 60)
    assert proc.returncode is not None
    return proc.returncode, stdout.decode(), time.monotonic() - started


async def test_cli_all_ok_then_faults(cell, tmp_path):
    config = tmp_path / "cell.toml"
    config.write_text(to_toml(cell.config))
    # The PC section reads the machine the tests run on (its own test uses a described one).
    status, out, wall_s = await doctor(config, "--json", "--skip", "pc")
    report = json.loads(out)
    assert status == 0, out
    assert report["exit_status"] == 0 and report["status"] == "ok"
    assert {c["status"] for c in report["checks"]} == {"ok"}
    assert len(report["checks"]) >= 20
    assert wall_s < 10.0, f"doctor took {wall_s:.1f} s"
    assert "program_started" not in cell.robot.event_kinds()

    cell.robot.protective_stop("doctor CLI test")
    cell.robot.set_remote_control(False)
    status, text, _ = await doctor(config, "--skip", "pc")
    assert status == 2
    failing = [line for line in text.splitlines() if not line.startswith("ok ")][:-1]  # the last line sums up
    assert [line.split()[:2] for line in failing] == [["fail", "robot.safety"], ["fail", "robot.remote_control"]]
    assert text.splitlines()[-1].endswith("s") and "2 fail" in text.splitlines()[-1]
    status, out, _ = await doctor(config, "--skip", "pc", "--json")
    report = json.loads(out)
    assert status == report["exit_status"] == 2
    assert [(c["name"], c["status"]) for c in report["checks"] if c["status"] != "ok"] == [
        ("robot.safety", "fail"), ("robot.remote_control", "fail")]


async def test_cli_warn_exits_1(cell, tmp_path):
    await cell.stop_sender()
    config = tmp_path / "cell.toml"
    data = dict(cell.config, haptic={**cell.config["haptic"]})
    config.write_text(to_toml(data))
    cell.robot.set_tcp((0.0, 0.0, 0.2, 0.0, 0.0, 0.0), payload_kg=1.0)
    status, out, _ = await doctor(config, "--json", "--skip", "pc,haptic")
    report = json.loads(out)
    assert status == 1
    assert [(c["name"], c["status"]) for c in report["checks"] if c["status"] != "ok"] == [("robot.tcp", "warn")]


async def test_cli_unknown_section(tmp_path):
    proc = await asyncio.create_subprocess_exec(sys.executable, "-m", "grasplook", "doctor", "--skip", "robots",
                                                stdout=asyncio.subprocess.PIPE, stderr=asyncio.subprocess.PIPE)
    _, stderr = await asyncio.wait_for(proc.communicate(), 60)
    assert proc.returncode == 2 and b"unknown section 'robots'" in stderr
