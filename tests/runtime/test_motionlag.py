"""The motion-lag estimator (kagami.runtime.motionlag): known shifts, residuals and overshoots
come back from signals built with them."""

from __future__ import annotations

import numpy as np
import pytest

from kagami.runtime.motionlag import (Stop, best_shift, motion_stops, natural_spline, overshoot, resample,
                                      window_lags)

DT = 0.005


def hand(t: np.ndarray) -> np.ndarray:
    """A hand moving in 3-D: two frequencies per axis (no two windows alike)."""
    return np.stack([0.10 * np.sin(2 * np.pi * 0.7 * t) + 0.03 * np.sin(2 * np.pi * 1.9 * t),
                     0.08 * np.cos(2 * np.pi * 0.45 * t + 0.3),
                     0.05 * np.sin(2 * np.pi * 1.3 * t + 1.0) + 0.9], axis=1)


@pytest.mark.parametrize("lag", [0.0, 0.0734, 0.151, 0.3, -0.042])
def test_window_lags_give_back_a_pure_delay(lag: float) -> None:
    grid = np.arange(0.0, 12.0, DT)
    h, r = hand(grid), hand(grid - lag)
    lags = window_lags(grid, h, r)
    assert len(lags) >= 10
    got = np.array([w.lag for w in lags])
    assert np.max(np.abs(got - lag)) < 0.5e-3  # sub-sample: the parabola refines the 5 ms grid
    assert min(w.correlation for w in lags) > 0.999
    assert max(float(w.residual.max()) for w in lags) < 1e-3


def test_a_lag_outside_the_search_range_gives_no_window() -> None:
    grid = np.arange(0.0, 12.0, DT)
    assert window_lags(grid, hand(grid), hand(grid - 0.7), max_lag_s=0.5) == []
    assert len(window_lags(grid, hand(grid), hand(grid - 0.7), max_lag_s=0.9)) >= 10


def test_windows_outside_the_valid_mask_are_left_out() -> None:
    grid = np.arange(0.0, 12.0, DT)
    h, r = hand(grid), hand(grid - 0.1)
    r[(grid > 5.0) & (grid < 7.0)] = 0.0  # the robot not tracking here: garbage
    valid = ~((grid > 5.0) & (grid < 7.0))
    lags = window_lags(grid, h, r, valid=valid)
    assert len(lags) >= 6 and np.allclose([w.lag for w in lags], 0.1, atol=0.5e-3)
    assert all(w.start + 2.0 <= 5.0 or w.start - 0.5 >= 7.0 for w in lags)
    assert len(window_lags(grid, h, r)) > len(lags)  # without the mask, the garbage windows count


def test_residual_is_the_distance_left_after_the_shift() -> None:
    grid = np.arange(0.0, 10.0, DT)
    offset = np.array([0.0, 0.02, 0.0])  # the robot's hand 20 mm beside the target, 0.1 s late
    lags = window_lags(grid, hand(grid), hand(grid - 0.1) + offset)
    assert np.allclose([w.lag for w in lags], 0.1, atol=0.5e-3)  # a constant offset does not move the lag
    res = np.concatenate([w.residual for w in lags])
    assert np.allclose(res, 0.02, atol=1e-3)


def test_a_still_hand_gives_no_window() -> None:
    grid = np.arange(0.0, 6.0, DT)
    h = np.tile([0.3, 0.2, 1.0], (len(grid), 1)) + 0.001 * np.sin(grid)[:, None]
    assert window_lags(grid, h, h) == []


def test_best_shift_picks_the_correlation_peak() -> None:
    n, lo, hi = 200, -10, 40
    t = np.arange(-hi, n - lo) * DT
    h = hand(t)
    r = hand(np.arange(n) * DT - 23 * DT)  # exactly 23 samples late
    lag, corr = best_shift(h, r, DT, lo, hi)
    assert lag == pytest.approx(23 * DT, abs=1e-4)  # the parabola through an exact peak stays within 0.1 ms
    assert corr == pytest.approx(1.0)
    with pytest.raises(ValueError):
        best_shift(h[:-1], r, DT, lo, hi)


def test_natural_spline_interpolates_and_is_exact_on_lines() -> None:
    t = np.sort(np.random.default_rng(1).uniform(0, 3, 40))
    x = np.stack([2.0 * t - 1.0, -0.5 * t], axis=1)
    grid = np.linspace(t[0], t[-1], 500)
    assert np.allclose(natural_spline(t, x, grid), np.stack([2.0 * grid - 1.0, -0.5 * grid], axis=1))
    y = np.sin(3 * t)
    assert np.allclose(natural_spline(t, y, t), y)  # passes through every knot
    dense = natural_spline(t, y, grid)
    inner = (grid > t[2]) & (grid < t[-3])
    assert np.max(np.abs(dense[inner] - np.sin(3 * grid[inner]))) < 2e-3  # 14 Hz-like knots: close
    with pytest.raises(ValueError):
        natural_spline(t[::-1], y, grid)


def test_resample_is_linear() -> None:
    t = np.array([0.0, 1.0, 3.0])
    x = np.array([[0.0, 1.0], [1.0, 1.0], [3.0, -1.0]])
    assert np.allclose(resample(t, x, np.array([0.5, 2.0])), [[0.5, 1.0], [2.0, 0.0]])


def _reach_and_hold(grid: np.ndarray, t_stop: float) -> np.ndarray:
    """Hand moves 0.3 m along x with a smoothstep ending at ``t_stop``, then rests."""
    s = np.clip((grid - (t_stop - 1.0)) / 1.0, 0.0, 1.0)
    x = 0.3 * s * s * (3 - 2 * s)
    return np.stack([x, np.zeros_like(x), np.ones_like(x)], axis=1)


def test_motion_stops_finds_the_rest_and_its_direction() -> None:
    grid = np.arange(0.0, 4.0, DT)
    stops = motion_stops(grid, _reach_and_hold(grid, 2.0))
    assert len(stops) == 1
    assert 1.7 < stops[0].t < 2.0  # the speed falls under the still threshold shortly before the end
    assert np.allclose(stops[0].direction, [1.0, 0.0, 0.0], atol=1e-6)


def test_overshoot_measures_the_pass_beyond_the_rest() -> None:
    grid = np.arange(0.0, 4.0, DT)
    h = _reach_and_hold(grid, 2.0)
    stop = motion_stops(grid, h)[0]
    late = _reach_and_hold(grid, 2.1)  # follows 0.1 s late, no overshoot
    assert overshoot(grid, late, stop) == pytest.approx(0.0, abs=1e-9)
    bump = late.copy()
    bump[:, 0] += 0.008 * np.exp(-((grid - 2.15) / 0.04) ** 2)  # an 8 mm pass beyond the rest
    assert overshoot(grid, bump, stop) == pytest.approx(0.008, abs=2e-4)
    offset = late + np.array([0.01, 0.0, 0.0])  # resting 10 mm off the target is not overshoot
    assert overshoot(grid, offset, stop) == pytest.approx(0.0, abs=1e-9)
    assert np.isnan(overshoot(grid, late, Stop(3.99, np.array([1.0, 0.0, 0.0]))))
