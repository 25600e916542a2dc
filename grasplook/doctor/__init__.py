"""`grasplook doctor`: bring-up checks, one small function per check, each returning a
:class:`~grasplook.doctor.result.Check` (name, ok / warn / fail, what was found, what to do).

Read-only by construction: no check moves the robot, powers it, writes an RTDE register,
activates the gripper, enables the haptic device's forces or changes the PC's settings.

- ``robot``: dashboard/RTDE/secondary reachable, model and controller generation, software,
  robot mode, safety mode, remote control, input registers free, pendant TCP and payload
- ``gripper``: the Robotiq URCap's socket, activation, object detection
- ``haptic``: packets on the UDP endpoint, or the Force Dimension SDK and its device
- ``camera``: every ``[[video]]`` source and the RealSense
- ``pc``: real-time priority, governor, /dev/cpu_dma_latency, clock, disk, host stalls, ports
- ``net``: control token, TLS certificate, allowed origins

``runner.run_checks`` runs them all; ``runner.fast_checks`` is the subset ``serve`` logs at start.
"""
