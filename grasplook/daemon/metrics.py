"""Prometheus metrics, collected at scrape time from the parts' own counters.

Nothing on the hot path touches prometheus_client: the control loop and the haptic
tracker keep plain ints; this collector reads them when /metrics is requested.
"""

from __future__ import annotations

from typing import Callable, Iterable

from prometheus_client import CollectorRegistry, generate_latest
from prometheus_client.core import CounterMetricFamily, GaugeMetricFamily
from prometheus_client.exposition import CONTENT_TYPE_LATEST


class AppCollector:
    def __init__(self, app) -> None:
        self.app = app

    def collect(self) -> Iterable:
        app = self.app
        tracker = app.tracker
        accepted = CounterMetricFamily("grasplook_haptic_accepted", "Haptic packets accepted")
        accepted.add_metric([], tracker.accepted)
        yield accepted
        dropped = CounterMetricFamily("grasplook_haptic_dropped", "Haptic packets dropped, by reason",
                                      labels=["reason"])
        for reason, count in sorted(tracker.dropped.items()):
            dropped.add_metric([reason], count)
        yield dropped
        control = CounterMetricFamily("grasplook_control_events", "Control loop outcomes, by kind", labels=["kind"])
        for kind, count in sorted(app.control.counters.items()):
            control.add_metric([kind], count)
        yield control
        twin = CounterMetricFamily("grasplook_twin_rejected_messages", "Twin client messages rejected, by code",
                                   labels=["code"])
        for code, count in sorted(app.twin.counters.items()):
            twin.add_metric([code], count)
        yield twin
        stalls = CounterMetricFamily("grasplook_host_stalls", "Times the daemon's process was not scheduled at all "
                                     "(a host stall: daemon/stalls.py), by kind", labels=["kind"])
        for kind in ("vm", "guest"):
            stalls.add_metric([kind], app.stalls.by_kind.get(kind, 0))
        yield stalls
        stalled = CounterMetricFamily("grasplook_host_stall_seconds", "Time the daemon spent in host stalls")
        stalled.add_metric([], app.stalls.total_s)
        yield stalled
        gauges: list[tuple[str, str, Callable[[], float]]] = [
            ("grasplook_twin_clients", "Connected twin websocket clients", lambda: len(app.twin.clients)),
            ("grasplook_twin_state_seq", "State messages broadcast", lambda: app.twin.seq),
            ("grasplook_twin_missed_ticks", "Broadcast ticks skipped because the loop was late",
             lambda: app.twin.missed_ticks),
            ("grasplook_robot_connected", "1 when the RTDE link is up", lambda: float(app.robot.connected)),
            ("grasplook_teleop_engaged", "1 while the operator is engaged", lambda: float(app.control.engaged)),
            ("grasplook_twin_dropped_frames", "State frames dropped for slow clients (connected clients)",
             lambda: sum(c.stats.dropped for c in app.twin.clients)),
        ]
        for name, doc, read in gauges:
            gauge = GaugeMetricFamily(name, doc)
            gauge.add_metric([], read())
            yield gauge


def make_registry(app) -> CollectorRegistry:
    registry = CollectorRegistry(auto_describe=False)
    registry.register(AppCollector(app))
    return registry


def render(registry: CollectorRegistry) -> tuple[bytes, str]:
    return generate_latest(registry), CONTENT_TYPE_LATEST
