"""The impairment model measured on simulated time: what each profile's delay, jitter, loss and
rate come to over many packets, against the figures it claims (tests/net/impairment.py)."""

import math
import statistics

import pytest

from tests.net.impairment import PROFILES, Impairment, Profile, from_rtt, gilbert_elliott, profile


def run(imp, rate_hz=1000.0, seconds=60.0, size=52, start_s=1000.0):
    """Packets at a steady rate: [(arrival_s, departure_s or None)]."""
    n = int(rate_hz * seconds)
    return [(t, imp.schedule(t, size)) for t in (start_s + i / rate_hz for i in range(n))]


def delays(results):
    return [d - t for t, d in results if d is not None]


def loss_runs(results):
    runs, current = [], 0
    for _, d in results:
        if d is None:
            current += 1
        elif current:
            runs.append(current)
            current = 0
    return runs


def binomial_bounds(p, n, sigmas=4.5):
    sd = math.sqrt(n * p * (1 - p))
    return n * p - sigmas * sd, n * p + sigmas * sd


def test_profiles_have_the_issue_figures():
    assert PROFILES["lan"].rtt_s == pytest.approx(0.0005)
    assert PROFILES["metro"].rtt_s == pytest.approx(0.010) and PROFILES["metro"].mean_loss == pytest.approx(0.001)
    c = PROFILES["continental"]
    assert (c.rtt_s, c.rtt_jitter_s, c.mean_loss, c.rate_bit_s) == pytest.approx((0.080, 0.010, 0.01, 20e6))
    p = PROFILES["poor"]
    assert (p.rtt_s, p.rtt_jitter_s, p.mean_loss, p.rate_bit_s) == pytest.approx((0.150, 0.030, 0.03, 2e6))
    assert p.loss == 0 and p.ge_p_good_to_bad > 0  # the loss is all bursty
    with pytest.raises(KeyError, match="known: lan, metro, continental, poor"):
        profile("mars")


@pytest.mark.parametrize("name", ["lan", "metro", "continental", "poor"])
def test_each_profile_measures_as_it_claims_one_way(name):
    p = PROFILES[name].without_rate()
    results = run(Impairment(p, seed=1))
    d = delays(results)
    assert statistics.fmean(d) == pytest.approx(p.delay_s, rel=0.05, abs=1e-6)
    assert statistics.pstdev(d) == pytest.approx(p.jitter_s, rel=0.10, abs=1e-6)
    lost = sum(1 for _, dep in results if dep is None)
    low, high = binomial_bounds(p.mean_loss, len(results), sigmas=4.5 if p.loss else 12)  # bursts widen it
    assert low <= lost <= high, f"{name}: {lost} of {len(results)} lost, expected {p.mean_loss:.2%}"


@pytest.mark.parametrize("rate_hz", [1000.0, 100.0, 10.0])
def test_order_preserving_jitter_never_reorders_and_keeps_its_spread(rate_hz):
    p = from_rtt("wobbly", 0.150, jitter=0.25, loss=0.01)  # 75 ms +- 27 ms one way: wide
    results = run(Impairment(p, seed=7), rate_hz=rate_hz, seconds=max(60.0, 20_000 / rate_hz))
    departures = [d for _, d in results if d is not None]
    assert all(b >= a for a, b in zip(departures, departures[1:]))
    d = delays(results)
    assert statistics.pstdev(d) == pytest.approx(p.jitter_s, rel=0.15)
    assert statistics.fmean(d) == pytest.approx(p.delay_s, rel=0.06)


def test_reordering_jitter_reorders_with_independent_delays():
    p = from_rtt("wifi", 0.080, jitter=0.375, reorder=True)  # 40 +- 21 ms one way
    results = run(Impairment(p, seed=3), seconds=20.0)
    departures = [d for _, d in results if d is not None]
    overtaken = sum(1 for a, b in zip(departures, departures[1:]) if b < a)
    assert overtaken > len(departures) * 0.2, "1 ms apart with 21 ms of spread: most neighbours should swap"
    d = delays(results)
    assert statistics.pstdev(d) == pytest.approx(p.jitter_s, rel=0.05)
    # independent draws: neighbouring delays do not correlate
    assert abs(statistics.correlation(d[:-1], d[1:])) < 0.05


def test_gilbert_elliott_loss_comes_in_bursts_and_random_loss_does_not():
    bursty = Profile("bursty", **gilbert_elliott(0.03, mean_burst=3.0))
    random_ = Profile("random", loss=0.03)
    runs_bursty = loss_runs(run(Impairment(bursty, seed=5), seconds=100.0))
    runs_random = loss_runs(run(Impairment(random_, seed=5), seconds=100.0))
    assert statistics.fmean(runs_bursty) == pytest.approx(3.0, rel=0.1)
    assert statistics.fmean(runs_random) == pytest.approx(1 / 0.97, rel=0.05)
    total_bursty, total_random = sum(runs_bursty), sum(runs_random)
    for total in (total_bursty, total_random):
        assert 0.025 * 100_000 < total < 0.035 * 100_000


def test_gilbert_elliott_with_partial_loss_in_the_bad_state():
    kw = gilbert_elliott(0.05, mean_burst=2.0, loss_bad=0.8)
    p = Profile("ge", **kw)
    assert p.mean_loss == pytest.approx(0.05)
    runs = loss_runs(run(Impairment(p, seed=11), seconds=100.0))
    assert statistics.fmean(runs) == pytest.approx(2.0, rel=0.1)
    assert sum(runs) == pytest.approx(5000, rel=0.1)


def test_rate_spaces_packets_by_their_size_and_drops_past_the_queue():
    p = Profile("narrow", delay_s=0.010, rate_bit_s=1e6)
    imp = Impairment(p, seed=0, queue_limit_s=0.05)
    # 1500-byte packets offered at 2x the rate (every 6 ms): each takes 12 ms on the link
    results = [(t, imp.schedule(t, 1500)) for t in (i * 0.006 for i in range(2000))]
    sent = [d for _, d in results if d is not None]
    gaps = [b - a for a, b in zip(sent, sent[1:])]
    assert min(gaps) == pytest.approx(0.012, abs=1e-9)
    goodput_bit_s = (len(sent) - 1) * 1500 * 8 / (sent[-1] - sent[0])
    assert goodput_bit_s == pytest.approx(1e6, rel=0.01)
    assert max(delays(results)) <= 0.010 + 0.05 + 0.012 + 1e-9  # never more than the queue's limit
    assert len(sent) == pytest.approx(1000, rel=0.02)  # the excess half dropped


def test_below_the_rate_nothing_waits():
    p = Profile("wide", delay_s=0.020, rate_bit_s=20e6)
    d = delays(run(Impairment(p), rate_hz=1000.0, seconds=5.0, size=52))
    assert max(d) == pytest.approx(0.020 + 52 * 8 / 20e6)


def test_same_seed_same_schedule_other_seed_another():
    p = PROFILES["poor"]
    a, b, c = (run(Impairment(p, seed=s), seconds=2.0) for s in (42, 42, 43))
    assert a == b
    assert a != c


def test_misuse_is_a_value_error():
    imp = Impairment(PROFILES["metro"])
    imp.schedule(10.0, 52)
    with pytest.raises(ValueError, match="time order"):
        imp.schedule(9.0, 52)
    with pytest.raises(ValueError, match="probability"):
        Profile("bad", loss=1.5)
    with pytest.raises(ValueError, match="never recovers"):
        Profile("stuck", ge_p_good_to_bad=0.1, ge_p_bad_to_good=0.0)


def test_a_quiet_spell_restarts_the_drift_without_reordering():
    imp = Impairment(PROFILES["poor"].without_rate(), seed=2)
    times = [0.0, 0.001, 0.002, 30.0, 30.001, 3600.0, 3600.001]
    deps = [imp.schedule(t, 52) for t in times]
    kept = [d for d in deps if d is not None]
    assert all(b >= a for a, b in zip(kept, kept[1:]))
