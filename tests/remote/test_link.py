"""The link figures (grasplook/remote/link.py) on made-up counts and times."""

import pytest

from grasplook.remote.link import LinkMeter


def meter():
    return LinkMeter(degraded_rtt_ms=150.0, degraded_loss=0.05, window_s=0.5)


def test_loss_from_sequence_gaps_over_a_window():
    m = meter()
    m.figures(0.0)
    for seq in range(1, 201):
        if seq % 10 != 5:  # every tenth lost
            m.haptic_seq(seq)
    figures = m.figures(0.5)
    assert figures["loss"] == pytest.approx(0.1, abs=0.006) and figures["degraded"]
    for seq in range(201, 401):  # the next window: none lost
        m.haptic_seq(seq)
    assert m.figures(1.0)["loss"] == 0.0


def test_reordered_packets_are_not_loss_and_wraps_are_not_gaps():
    m = meter()
    m.figures(0.0)
    for seq in [2 ** 32 - 2, 2 ** 32 - 1, 1, 0, 2, 3]:  # 0 after 1: reordered, across the wrap
        m.haptic_seq(seq)
    assert m.figures(0.6)["loss"] == 0.0


def test_rtt_is_the_median_of_recent_echoes_and_degrades_past_the_threshold():
    m = meter()
    for rtt_s in (0.080, 0.082, 0.5, 0.081):  # one late echo does not move the median
        m.rtt_sample(rtt_s)
    figures = m.figures(0.0)
    assert figures["rtt_ms"] == pytest.approx(81.5) and not figures["degraded"]
    for _ in range(9):
        m.rtt_sample(0.2)
    assert m.figures(0.1)["degraded"] and m.figures(0.1)["rtt_ms"] == 200.0


def test_bandwidth_over_the_window():
    m = meter()
    m.figures(0.0)
    m.received(6250)   # 50 kbit in 0.5 s
    m.sent(62500)
    figures = m.figures(0.5)
    assert figures["in_kbit_s"] == pytest.approx(100.0) and figures["out_kbit_s"] == pytest.approx(1000.0)
    assert m.figures(0.6)["in_kbit_s"] == pytest.approx(100.0)  # held until the next window closes
