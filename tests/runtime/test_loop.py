"""Rate loop on absolute deadlines and its statistics (no wall-clock performance assertions)."""

from __future__ import annotations

import threading
import time

import pytest

from kagami.runtime.loop import LoopTimer, RateLoop, sleep_until


def test_timer_statistics_by_definition() -> None:
    t = LoopTimer(200.0)
    start = 1_000_000_000
    period = t.period_ns
    assert period == 5_000_000
    # ticks start exactly on the grid except one 0.5 ms late; compute 1 ms each
    lateness = [0, 0, 500_000, 0, 0]
    for k, late in enumerate(lateness):
        s = start + k * period + late
        t.record(start + k * period, s, s + 1_000_000)
    st = t.stats()
    assert st.ticks == 5 and st.missed == 0
    assert st.compute_ms_p50 == pytest.approx(1.0)
    # periods: 5, 5.5, 4.5, 5 ms -> |jitter| 0, 0.5, 0.5, 0
    assert sorted(t.jitter_samples_ms().round(6)) == [0.0, 0.0, 0.5, 0.5]
    assert st.jitter_ms_p99 == pytest.approx(0.5, abs=1e-3)
    t.record_miss(2)
    assert t.stats().missed == 2


def test_loop_stops_on_event_and_counts_ticks() -> None:
    stop = threading.Event()
    ticks: list[int] = []

    def tick(now: int) -> None:
        ticks.append(now)
        if len(ticks) >= 20:
            stop.set()

    loop = RateLoop(500.0, tick, stop)
    th = loop.start()
    th.join(10)
    assert not th.is_alive()
    assert len(ticks) >= 20
    assert all(b > a for a, b in zip(ticks, ticks[1:]))


def test_ticks_follow_absolute_grid_despite_work() -> None:
    """Deadlines are t0 + k*T: a tick that takes 40 % of the period does not stretch the period."""
    stop = threading.Event()
    starts: list[int] = []
    period_ns = 10_000_000

    def tick(now: int) -> None:
        starts.append(now)
        time.sleep(0.004)
        if len(starts) >= 30:
            stop.set()

    loop = RateLoop(100.0, tick, stop)
    loop.run()
    span = starts[-1] - starts[0]
    n = len(starts) - 1 + loop.timer.missed
    # with sleep(period) after the work the span would be ~1.4 x n x T; on the grid it is n x T
    # (+ at most one period of late wake-up at the end)
    assert span <= n * period_ns + period_ns + 5_000_000


def test_overrun_counts_missed_deadlines() -> None:
    stop = threading.Event()
    calls = [0]

    def tick(now: int) -> None:
        calls[0] += 1
        if calls[0] == 2:
            time.sleep(0.035)  # 3.5 periods of 10 ms
        if calls[0] >= 5:
            stop.set()

    loop = RateLoop(100.0, tick, stop)
    loop.run()
    assert loop.timer.missed >= 3


def test_tick_errors_go_to_handler_and_loop_continues() -> None:
    stop = threading.Event()
    errors: list[BaseException] = []
    calls = [0]

    def tick(now: int) -> None:
        calls[0] += 1
        if calls[0] >= 5:
            stop.set()
        raise RuntimeError("boom")

    RateLoop(1000.0, tick, stop, on_error=errors.append).run()
    assert calls[0] >= 5 and len(errors) == calls[0]


def test_sleep_until_returns_false_when_stopped() -> None:
    stop = threading.Event()
    stop.set()
    assert sleep_until(time.monotonic_ns() + 5_000_000_000, stop) is False
    assert sleep_until(time.monotonic_ns() - 1) is True


def test_invalid_rate() -> None:
    with pytest.raises(ValueError):
        RateLoop(0.0, lambda now: None, threading.Event())
