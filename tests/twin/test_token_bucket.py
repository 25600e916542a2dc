"""The twin's per-client rate limits (commands, xr_input): a token bucket, full at first."""

from grasplook.twin.server_clients import TokenBucket


def test_a_burst_up_to_the_rate_then_one_per_period():
    bucket = TokenBucket(8.0)
    assert sum(bucket.take(100.0) for _ in range(15)) == 8        # the burst: rate_hz messages at once
    assert not bucket.take(100.0625)                               # half a token back: still refused
    assert bucket.take(100.125)                                    # one period (1/8 s) later: one more
    assert sum(bucket.take(200.0) for _ in range(15)) == 8        # idle for long: full again, never more
