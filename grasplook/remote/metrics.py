"""The gateway's Prometheus families: its peers and each peer's link figures (``state.link``).

Served by the gateway at ``GET /metrics`` to clients on its own host only (its port faces the
operator's network), and folded into the daemon's own ``/metrics`` by the relay on the twin's
port (grasplook/remote/relay.py), so a lab scrapes one target. Collected at scrape time from
the peers' own counters and link meters; a scrape never rolls a meter's window early.

Peers are labelled by the order they connected (``peer="3"``), never by their connection id:
that id is the viewer's capability to end its own connection (``DELETE /webrtc/<id>``).
"""

from __future__ import annotations

from typing import Iterable

from prometheus_client import CollectorRegistry, generate_latest
from prometheus_client.core import CounterMetricFamily, GaugeMetricFamily
from prometheus_client.exposition import CONTENT_TYPE_LATEST

CONTENT_TYPE = CONTENT_TYPE_LATEST

LINK_FIGURES = (  # state.link key, family, help, scale to the family's unit
    ("rtt_ms", "grasplook_remote_link_rtt_seconds", "The peer's measured round trip", 1e-3),
    ("loss", "grasplook_remote_link_loss_ratio", "The fraction of the operator's haptic packets lost", 1.0),
    ("in_kbit_s", "grasplook_remote_link_in_bits_per_second", "Data-channel payload received from the peer", 1e3),
    ("out_kbit_s", "grasplook_remote_link_out_bits_per_second", "Data-channel payload sent to the peer", 1e3),
)
PEER_COUNTERS = ("haptic_in", "haptic_dropped", "replies_out", "replies_dropped", "states_out", "states_skipped",
                 "commands_in", "frames_out", "frames_skipped", "frames_refused", "parts_out")


class GatewayCollector:
    def __init__(self, gateway) -> None:
        self.gateway = gateway

    def collect(self) -> Iterable:
        gateway = self.gateway
        peers = GaugeMetricFamily("grasplook_remote_peers", "Connected WebRTC peers, by role", labels=["role"])
        for role in ("operator", "viewer"):
            peers.add_metric([role], sum(1 for peer, _ in gateway.peers.values() if peer.role == role))
        yield peers
        refused = CounterMetricFamily("grasplook_remote_requests_refused",
                                      "Signalling requests refused, by HTTP status", labels=["status"])
        for status, count in sorted(gateway.refused.items()):
            refused.add_metric([str(status)], count)
        yield refused
        rows = [(str(gateway.numbers[peer_id]), peer) for peer_id, (peer, _) in gateway.peers.items()]
        labels = ["peer", "role"]
        figures = [(peer_label, peer, peer.link()) for peer_label, peer in rows]
        for key, name, doc, scale in LINK_FIGURES:
            family = GaugeMetricFamily(name, doc, labels=labels)
            for peer_label, peer, link in figures:
                if link.get(key) is not None:   # not measured yet: no sample rather than a made-up one
                    family.add_metric([peer_label, peer.role], link[key] * scale)
            yield family
        degraded = GaugeMetricFamily("grasplook_remote_link_degraded", "1 while the link is past [remote] thresholds",
                                     labels=labels)
        for peer_label, peer, link in figures:
            degraded.add_metric([peer_label, peer.role], float(bool(link.get("degraded"))))
        yield degraded
        for counter in PEER_COUNTERS:
            counts = CounterMetricFamily(f"grasplook_remote_peer_{counter}", f"The peer's {counter.replace('_', ' ')}",
                                         labels=labels)
            for peer_label, peer in rows:
                counts.add_metric([peer_label, peer.role], peer.counter_values()[counter])
            yield counts


def make_registry(gateway) -> CollectorRegistry:
    registry = CollectorRegistry(auto_describe=False)
    registry.register(GatewayCollector(gateway))
    return registry


def render(registry: CollectorRegistry) -> bytes:
    return generate_latest(registry)
