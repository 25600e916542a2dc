"""The scheduling of the daemon's helper processes that render, encode or record video.

Its own module (no numpy, no OpenCV) so that a child that only writes files, the video
recorder's (grasplook/trials/video_child.py), lowers itself before anything starts threads.
"""

from __future__ import annotations

import os
import threading

THREAD_NICENESS = 10


def lower_thread_priority() -> None:
    """Nice +10 and never real-time, for a process that only renders, encodes or records (the
    mock video views' children, the JPEG encoders, the video recorder: a GIL of their own, so
    nothing waits on them); off the control CPU when the daemon pinned one. Threads the process
    starts afterwards inherit both. Not SCHED_IDLE like perception's children: the operator
    watches these streams, and an idle class would freeze them whenever anything is busy."""
    from grasplook.realtime import leave_realtime, off_the_control_cpu

    leave_realtime()
    off_the_control_cpu()
    try:
        os.setpriority(os.PRIO_PROCESS, threading.get_native_id(), THREAD_NICENESS)
    except (AttributeError, OSError):  # not on this platform, or not permitted: carry on
        pass
