"""One way to run a long-lived command: `run_service(main)`.

For `grasplook mock robot|gripper|haptic`, `replay` and the like: uvloop where it is
installed (the standard loop elsewhere), SIGINT and SIGTERM both set the `stop` event that
`main(stop)` waits on (so the service closes its sockets and the exit status is 0), logging
on stderr in the daemon's format, and `ports_line` for the one line that tells scripts and
tests where the service listens.
"""

from __future__ import annotations

import asyncio
import signal
import subprocess
import threading
from typing import Any, Awaitable, Callable, Coroutine, Mapping

from grasplook import logs
from grasplook.errors import ListenError

STOP_SIGNALS = (signal.SIGINT, signal.SIGTERM)


def run_service(main: Callable[[asyncio.Event], Awaitable[int | None]], *, log_level: str = "info") -> int:
    """Run `await main(stop)` to completion; its return value (None = 0) is the exit status."""
    logs.configure(log_level)

    async def with_signals() -> int:
        stop = asyncio.Event()
        loop = asyncio.get_running_loop()
        # Signals reach the main thread only; run elsewhere (a test's executor), it stops when main returns.
        handled = STOP_SIGNALS if threading.current_thread() is threading.main_thread() else ()
        for sig in handled:
            loop.add_signal_handler(sig, stop.set)
        try:
            return await main(stop) or 0
        finally:
            for sig in handled:
                loop.remove_signal_handler(sig)

    try:
        import uvloop
    except ImportError:  # Windows: the standard loop
        return asyncio.run(with_signals())
    return uvloop.run(with_signals())


async def until_stopped(work: Coroutine[Any, Any, Any], stop: asyncio.Event) -> tuple[bool, Any]:
    """Run `work` until it returns or `stop` is set (then it is cancelled and awaited).
    Returns (finished, its result or None); its exception, if it raised, propagates."""
    task, stopped = asyncio.ensure_future(work), asyncio.ensure_future(stop.wait())
    try:
        await asyncio.wait({task, stopped}, return_when=asyncio.FIRST_COMPLETED)
    finally:
        stopped.cancel()
        finished = task.done()
        if not finished:
            task.cancel()
            await asyncio.gather(task, return_exceptions=True)
    return (True, task.result()) if finished else (False, None)


def ports_line(what: str, host: str, ports: Mapping[str, int | None]) -> str:
    """`mock robot ur3 on 127.0.0.1: rtde 30004, script 30002 (Ctrl-C stops)`: ports that are None are left out."""
    listed = ", ".join(f"{name} {port}" for name, port in ports.items() if port is not None)
    return f"{what} on {host}: {listed} (Ctrl-C stops)"


async def listen(starting, setting: str, host: str, port: int | None) -> None:
    """Await a server's bind; failing, one ListenError line naming the address and the setting."""
    try:
        await starting
    except OSError as exc:
        cause = exc.__cause__ if exc.errno is None and isinstance(exc.__cause__, OSError) else exc  # uvloop's UDP
        where = host if port is None else f"{host}:{port}"
        detail = str(exc) if port is None else (cause.strerror or str(cause))
        raise ListenError(f"cannot listen on {where} (setting {setting}): {detail}") from None


def stop_child(process: subprocess.Popen | None, timeout_s: float = 10.0) -> int | None:
    """SIGTERM a child process that still runs, wait up to *timeout_s*, then SIGKILL it; its exit
    status (None: there was none to stop)."""
    if process is None:
        return None
    if process.poll() is None:
        process.terminate()
        try:
            return process.wait(timeout_s)
        except subprocess.TimeoutExpired:
            process.kill()
    return process.wait()
