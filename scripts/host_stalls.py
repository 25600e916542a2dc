#!/usr/bin/env python3
"""Run a command as if on a VM whose host takes it off the CPUs now and then.

    python scripts/host_stalls.py [options] -- COMMAND [ARG...]

A host stall freezes the whole guest: nothing in it runs, whatever its priority, and when it
resumes every clock has jumped by the stall. The cgroup v1 ``freezer`` controller does the
same to one process tree: COMMAND and everything it starts go into a new freezer cgroup, and
this script (outside it, at SCHED_FIFO, standing in for the host) freezes that cgroup for
``--min-ms``…``--max-ms`` at random intervals (exponential, mean ``--mean-interval-s``, never
closer than ``--min-interval-s``). Processes outside the tree keep running, as another VM's
would.

``--cpu-quota F`` also puts the tree in a ``cpu`` cgroup limited to F CPUs (CFS quota: host
throttling). SCHED_FIFO inside a cpu cgroup needs real-time runtime there
(``cpu.rt_runtime_us``), or the kernel refuses the policy; this script gives the cgroup
``--rt-runtime-us`` of it (default 900000 of every 1000000), so the daemon's real-time loop
still gets its class.

Each stall is logged as a JSON line (monotonic start, duration) to ``--log`` (default: stderr
summary only), so a daemon's own count can be compared with what was done to it. The exit
status is COMMAND's. Linux, root (or write access to the cgroup hierarchy) only.

Default severity: 100–300 ms stalls, one every 2 s on average — harsher than the ~100 ms
about once a second that our VMs' host was measured doing (docs/deployment.md).
"""

from __future__ import annotations

import argparse
import json
import os
import random
import signal
import subprocess
import sys
import time
from pathlib import Path

FREEZER_ROOT = Path("/sys/fs/cgroup/freezer")
CPU_ROOT = Path("/sys/fs/cgroup/cpu")
FREEZE_SETTLE_S = 1.0  # freezer.state goes FREEZING → FROZEN; never wait longer than this


def _parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[1], formatter_class=argparse.RawTextHelpFormatter)
    p.add_argument("--min-ms", type=float, default=100.0, help="shortest stall (default 100)")
    p.add_argument("--max-ms", type=float, default=300.0, help="longest stall (default 300)")
    p.add_argument("--mean-interval-s", type=float, default=2.0,
                   help="mean time between stalls, start to start (default 2.0)")
    p.add_argument("--min-interval-s", type=float, default=0.5, help="least time between stalls (default 0.5)")
    p.add_argument("--cpu-quota", type=float, default=None, help="also limit the tree to this many CPUs")
    p.add_argument("--rt-runtime-us", type=int, default=900_000,
                   help="real-time runtime per second for the cpu cgroup (default 900000)")
    p.add_argument("--seed", type=int, default=None, help="random seed (default: from the clock)")
    p.add_argument("--log", type=Path, default=None, help="write each stall as a JSON line here")
    p.add_argument("command", nargs=argparse.REMAINDER, help="-- COMMAND [ARG...]")
    return p


class Cgroups:
    """The freezer (and optional cpu) cgroup COMMAND runs in; removed on close."""

    def __init__(self, name: str, cpu_quota: float | None, rt_runtime_us: int) -> None:
        if not (FREEZER_ROOT / "cgroup.procs").exists():
            raise SystemExit(f"host_stalls: no cgroup v1 freezer at {FREEZER_ROOT} (mount it, or run on a host "
                             "that has one)")
        self.freezer = FREEZER_ROOT / name
        self.freezer.mkdir()
        self.cpu: Path | None = None
        if cpu_quota is not None:
            self.cpu = CPU_ROOT / name
            self.cpu.mkdir()
            period_us = 100_000
            (self.cpu / "cpu.cfs_period_us").write_text(str(period_us))
            (self.cpu / "cpu.cfs_quota_us").write_text(str(int(cpu_quota * period_us)))
            try:
                (self.cpu / "cpu.rt_runtime_us").write_text(str(rt_runtime_us))
            except OSError as exc:  # the parent has less to give: SCHED_FIFO inside will be refused
                print(f"host_stalls: cpu.rt_runtime_us={rt_runtime_us} refused ({exc}); real-time threads in the "
                      "tree will fall back to the normal class", file=sys.stderr)

    def join(self) -> None:
        """Called in the child before exec: it and all it starts belong to the cgroups."""
        pid = str(os.getpid())
        (self.freezer / "cgroup.procs").write_text(pid)
        if self.cpu is not None:
            (self.cpu / "cgroup.procs").write_text(pid)

    def _state(self) -> str:
        return (self.freezer / "freezer.state").read_text().strip()

    def freeze(self) -> None:
        (self.freezer / "freezer.state").write_text("FROZEN")
        deadline = time.monotonic() + FREEZE_SETTLE_S
        while self._state() != "FROZEN" and time.monotonic() < deadline:
            time.sleep(0.0005)

    def thaw(self) -> None:
        (self.freezer / "freezer.state").write_text("THAWED")

    def close(self) -> None:
        self.thaw()
        for group in (self.freezer, self.cpu):
            if group is None:
                continue
            for _ in range(200):  # the tree's last processes leave as they exit
                try:
                    group.rmdir()
                    break
                except OSError:
                    time.sleep(0.05)


def _stand_in_for_the_host() -> None:
    """The stalls' timing must not depend on the load inside or beside the tree."""
    try:
        os.sched_setscheduler(0, os.SCHED_FIFO, os.sched_param(90))
    except (OSError, AttributeError) as exc:
        print(f"host_stalls: running without SCHED_FIFO ({exc}); stall timing may drift under load", file=sys.stderr)


def main(argv: list[str] | None = None) -> int:
    args = _parser().parse_args(argv)
    command = args.command[1:] if args.command[:1] == ["--"] else args.command
    if not command:
        raise SystemExit("host_stalls: give the command after --")
    if not 0 < args.min_ms <= args.max_ms:
        raise SystemExit("host_stalls: need 0 < --min-ms <= --max-ms")
    rng = random.Random(args.seed)
    groups = Cgroups(f"grasplook-stalls-{os.getpid()}", args.cpu_quota, args.rt_runtime_us)
    log_file = open(args.log, "w") if args.log else None  # noqa: SIM115 — closed in finally
    stalls: list[float] = []
    try:
        child = subprocess.Popen(command, preexec_fn=groups.join)
        for sig in (signal.SIGINT, signal.SIGTERM):  # the tree must never stay frozen
            signal.signal(sig, lambda signum, _frame: (groups.thaw(), child.send_signal(signum)))
        _stand_in_for_the_host()
        next_s = time.monotonic() + max(args.min_interval_s, rng.expovariate(1.0 / args.mean_interval_s))
        while child.poll() is None:
            now = time.monotonic()
            if now < next_s:
                time.sleep(min(0.05, next_s - now))
                continue
            duration_s = rng.uniform(args.min_ms, args.max_ms) / 1000.0
            start = time.monotonic()
            groups.freeze()
            time.sleep(max(0.0, start + duration_s - time.monotonic()))
            groups.thaw()
            real_s = time.monotonic() - start
            stalls.append(real_s)
            if log_file is not None:
                log_file.write(json.dumps({"t_monotonic_s": round(start, 6), "duration_s": round(real_s, 6)}) + "\n")
                log_file.flush()
            next_s = start + max(args.min_interval_s, rng.expovariate(1.0 / args.mean_interval_s))
        status = child.returncode if child.returncode >= 0 else 128 - child.returncode
    finally:
        groups.close()
        if log_file is not None:
            log_file.close()
    total = sum(stalls)
    longest = max(stalls, default=0.0)
    print(f"host_stalls: {len(stalls)} stalls, {total:.1f} s frozen in all, longest {longest * 1000:.0f} ms",
          file=sys.stderr)
    return status


if __name__ == "__main__":
    sys.exit(main())
