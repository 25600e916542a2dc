"""What the perception child processes (detector, mock renderer) share."""

from __future__ import annotations

import multiprocessing
import os
import signal
import sys
import threading

from grasplook.realtime import lowest_priority


def spawn_context():
    """Spawned, not forked: the daemon has threads, and a forked child would inherit their locks."""
    return multiprocessing.get_context("spawn")


def lower_priority() -> str:
    """Run below everything (SCHED_IDLE, else nice 19): when the cores are busy the control
    loop and every other program go first and perception takes what is left. Nice levels
    alone are weak on Linux: a nice-10 child still takes the daemon's core for milliseconds."""
    return lowest_priority()


def set_process_name(name: str) -> None:
    """The name `ps`, `top` and `/health` `processes` show (Linux: the 15-character comm);
    "grasplook-" is shortened to "gl-". Nothing elsewhere."""
    short = name.replace("grasplook-", "gl-", 1).encode()[:15]
    try:
        import ctypes

        ctypes.CDLL(None).prctl(15, ctypes.c_char_p(short), 0, 0, 0)  # PR_SET_NAME
    except (OSError, AttributeError):
        pass


def _child_main(target, conn, name, *args) -> None:
    """The child's entry: Ctrl-C in a terminal reaches the whole process group, but only the
    parent decides when a child ends (it closes the pipe), so the child ignores SIGINT rather
    than dying mid-frame with a traceback.

    Once the target returns the child leaves without the interpreter's teardown: it holds
    nothing to save, and tearing torch down took 1.2 s of every detector's close (the parent
    waits for the exit)."""
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    set_process_name(name)
    target(conn, *args)
    conn.close()
    sys.stdout.flush()
    sys.stderr.flush()
    os._exit(0)


def requests(conn):
    """In the child: each request the parent sends, until it sends None or goes away (EOF)."""
    while True:
        try:
            request = conn.recv()
        except EOFError:
            return
        if request is None:
            return
        yield request


class ChildWorker:
    """A spawned child answering one request at a time over a pipe.

    `target(conn, *args)` runs in the child: it reads requests (``for request in
    requests(conn)``), answers each with `conn.send(...)`, and returns on `None` or EOF.
    """

    def __init__(self, target, args: tuple, name: str) -> None:
        context = spawn_context()
        self._conn, child = context.Pipe()
        self._process = context.Process(target=_child_main, args=(target, child, name, *args), name=name,
                                        daemon=True)
        self._process.start()
        child.close()
        self._lock = threading.Lock()

    @property
    def alive(self) -> bool:
        return self._process.is_alive()

    @property
    def exitcode(self) -> int | None:
        return self._process.exitcode

    def receive(self, timeout_s: float):
        """The child's next unsolicited message (e.g. "ready"); TimeoutError when none comes."""
        if not self._conn.poll(timeout_s):
            raise TimeoutError(f"no message from the child within {timeout_s:g} s")
        return self._conn.recv()

    def request(self, message):
        with self._lock:
            self._conn.send(message)
            return self._conn.recv()

    def close(self) -> None:
        with self._lock:
            try:
                self._conn.send(None)
            except (BrokenPipeError, OSError):
                pass
            self._conn.close()
        self._process.join(timeout=2.0)
        if self._process.is_alive():
            self._process.kill()
