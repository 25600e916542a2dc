"""scripts/host_stalls.py freezes a command's whole tree as a host stall would, logs each stall,
and passes the command's exit status on. Needs the cgroup v1 freezer and root (skipped without)."""

import json
import os
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
SCRIPT = ROOT / "scripts" / "host_stalls.py"
FREEZER = Path("/sys/fs/cgroup/freezer/cgroup.procs")

pytestmark = pytest.mark.skipif(not FREEZER.exists() or os.geteuid() != 0,
                                reason="needs the cgroup v1 freezer (/sys/fs/cgroup/freezer) and root")

def test_the_tree_is_frozen_at_the_logged_times_and_the_exit_status_passes_through(tmp_path):
    probe = tmp_path / "probe.py"
    probe.write_text(
        "import json, subprocess, sys, time\n"
        "def gaps(seconds):\n"
        "    out, last, end = [], time.monotonic(), time.monotonic() + seconds\n"
        "    while (now := time.monotonic()) < end:\n"
        "        if now - last > 0.06:\n"
        "            out.append([last, now])\n"
        "        last = now\n"
        "        time.sleep(0.001)\n"
        "    return out\n"
        "if sys.argv[1:] == ['grandchild']:\n"
        "    print(json.dumps(gaps(2.5)), flush=True)\n"
        "    sys.exit(0)\n"
        "g = subprocess.Popen([sys.executable, __file__, 'grandchild'], stdout=subprocess.PIPE, text=True)\n"
        "mine = gaps(2.5)\n"
        "print(json.dumps({'child': mine, 'grandchild': json.loads(g.communicate()[0])}), flush=True)\n"
        "sys.exit(3)\n")
    log = tmp_path / "stalls.jsonl"
    emulator = subprocess.Popen([sys.executable, str(SCRIPT), "--min-ms", "100", "--max-ms", "150",
                                 "--mean-interval-s", "0.4", "--min-interval-s", "0.3", "--seed", "5",
                                 "--log", str(log), "--", sys.executable, str(probe)],
                                stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    stdout, stderr = emulator.communicate(timeout=60)
    assert emulator.returncode == 3, stderr
    seen = json.loads(stdout.strip().splitlines()[-1])
    stalls = [json.loads(line) for line in log.read_text().splitlines()]
    assert len(stalls) >= 3, stalls
    # (at least as long as asked; longer where the suite itself runs under the emulator, whose
    # stalls freeze this inner "host" too)
    assert all(s["duration_s"] >= 0.1 for s in stalls), stalls
    for who in ("child", "grandchild"):  # every stall froze both processes
        for s in stalls[:-1]:  # (the last may come as the probe ends)
            start, end = s["t_monotonic_s"], s["t_monotonic_s"] + s["duration_s"]
            assert any(a <= start + 0.01 and b >= end - 0.01 for a, b in seen[who]), (who, s, seen[who])
    assert "stalls" in stderr and not Path(f"/sys/fs/cgroup/freezer/grasplook-stalls-{emulator.pid}").exists()
