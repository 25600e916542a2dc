"""What a test module may not leave behind: child processes and threads of the test process.

Allowed: the multiprocessing resource tracker (one per process, by design), tqdm's monitor
thread, and idle default-executor threads of closed event loops (``asyncio_N``), which end
with the process. Anything else still alive `grace_s` after a module's teardown is reported
and ended (children killed; threads cannot be, they are only reported).
"""

from __future__ import annotations

import os
import re
import signal
import threading
import time
from pathlib import Path

ALLOWED_THREADS = re.compile(r"MainThread|tqdm_monitor|asyncio_\d+")
ALLOWED_CHILDREN = ("multiprocessing.resource_tracker",)


def children(pid: int) -> dict[int, str]:
    """Live (not zombie) child processes of *pid*: {pid: command line}."""
    out = {}
    for entry in Path("/proc").iterdir():
        if not entry.name.isdigit():
            continue
        try:
            stat = (entry / "stat").read_text()
            cmdline = (entry / "cmdline").read_bytes().replace(b"\0", b" ").decode(errors="replace").strip()
        except OSError:
            continue
        fields = stat[stat.rfind(")") + 2:].split()
        if int(fields[1]) == pid and fields[0] != "Z":
            out[int(entry.name)] = cmdline
    return out


class Leaks:
    def __init__(self, grace_s: float = 3.0) -> None:
        self.grace_s = grace_s
        self.enabled = Path("/proc/self/stat").exists()

    def _found(self) -> tuple[dict[int, str], list[str]]:
        kids = {pid: cmd for pid, cmd in children(os.getpid()).items()
                if not any(allowed in cmd for allowed in ALLOWED_CHILDREN)} if self.enabled else {}
        threads = [t.name for t in threading.enumerate() if t.is_alive() and not ALLOWED_THREADS.fullmatch(t.name)]
        return kids, threads

    def check_and_end(self) -> list[str]:
        deadline = time.monotonic() + self.grace_s
        kids, threads = self._found()
        while (kids or threads) and time.monotonic() < deadline:
            time.sleep(0.05)  # a child or thread on its way out gets a moment
            kids, threads = self._found()
        problems = []
        if kids:
            problems.append("child processes " + ", ".join(f"{pid} ({cmd[:100]})" for pid, cmd in kids.items()))
            for pid in kids:
                try:
                    os.kill(pid, signal.SIGKILL)
                except ProcessLookupError:
                    pass
        if threads:
            problems.append("threads " + ", ".join(sorted(threads)))
        return problems
