"""The interpolant as an equation: exact for quadratics, velocity = d/dt of position, C1 at the
knots, bounded error on a smooth trajectory sampled at a jittered 14 Hz, limited extrapolation."""

from __future__ import annotations

import numpy as np
import pytest

from kagami.sync.interpolate import Sample, hermite, interpolate, parabola_slope

RNG = np.random.default_rng(7)
NAMES = ("a", "b")


def _knots(n: int, period: float = 1 / 14, jitter: float = 0.3) -> np.ndarray:
    steps = period * (1 + jitter * RNG.uniform(-1, 1, n))
    return np.cumsum(steps)


def _samples(ts: np.ndarray, f) -> list[Sample]:
    return [Sample(int(round(t * 1e9)), NAMES, f(round(t * 1e9) / 1e9), np.ones(2)) for t in ts]


def _quad(t: float) -> np.ndarray:
    return np.array([[0.3 + 0.2 * t - 0.7 * t * t, -0.1, 1.0 + 0.05 * t], [0.1 * t * t, 0.4 - t, 2.0]])


def _dquad(t: float) -> np.ndarray:
    return np.array([[0.2 - 1.4 * t, 0.0, 0.05], [0.2 * t, -1.0, 0.0]])


def test_parabola_slope_is_the_exact_derivative_of_a_quadratic() -> None:
    t = [0.0, 0.07, 0.16]
    p = [np.array([3 - 2 * x + 5 * x * x]) for x in t]
    for at in (0.0, 0.07, 0.16, 0.3):
        assert parabola_slope(t, p, at) == pytest.approx([-2 + 10 * at], abs=1e-9)


def test_hermite_endpoints() -> None:
    p0, p1, m0, m1 = np.array([1.0]), np.array([2.0]), np.array([0.5]), np.array([-3.0])
    assert hermite(0.0, 0.1, p0, p1, m0, m1, 0.0) == (pytest.approx(p0), pytest.approx(m0))
    assert hermite(0.0, 0.1, p0, p1, m0, m1, 0.1) == (pytest.approx(p1), pytest.approx(m1))


def test_quadratic_trajectory_is_reproduced_exactly_with_jittered_stamps() -> None:
    ts = _knots(12)
    samples = _samples(ts, _quad)
    for t in RNG.uniform(ts[0], ts[-1], 200):
        t_ns = int(t * 1e9)
        r = interpolate(samples, t_ns, 100_000_000)
        assert r is not None and not r.extrapolated
        assert r.values == pytest.approx(_quad(t_ns / 1e9), abs=1e-9)
        assert r.rates == pytest.approx(_dquad(t_ns / 1e9), abs=1e-7)


def test_velocity_is_the_time_derivative_of_the_interpolated_position() -> None:
    ts = _knots(10)
    samples = _samples(ts, lambda t: np.array([[np.sin(3 * t), np.cos(2 * t), t ** 3], [0, 0, 0]]))
    h = 1e-5
    for t in RNG.uniform(ts[1], ts[-2], 50):
        r = interpolate(samples, int(t * 1e9), 0)
        hi = interpolate(samples, int((t + h) * 1e9), 0)
        lo = interpolate(samples, int((t - h) * 1e9), 0)
        fd = (hi.values - lo.values) / ((int((t + h) * 1e9) - int((t - h) * 1e9)) / 1e9)
        assert r.rates == pytest.approx(fd, abs=1e-4)


def test_interpolant_is_c1_at_the_knots_and_passes_through_samples() -> None:
    ts = _knots(8)
    samples = _samples(ts, lambda t: np.array([[np.sin(5 * t), t, 0.0], [0.0, 0.0, np.exp(t)]]))
    for s in samples[1:-1]:
        at = interpolate(samples, s.t_ns, 0)
        assert at.values == pytest.approx(s.values, abs=1e-12)
        before = interpolate(samples, s.t_ns - 1000, 0)
        after = interpolate(samples, s.t_ns + 1000, 0)
        assert before.rates == pytest.approx(after.rates, abs=1e-4)


def test_error_bound_on_a_human_like_motion_at_14_hz() -> None:
    """A 0.5 Hz, 10 cm hand oscillation sampled at 14 Hz +-30 % jitter: < 1 mm, < 1 cm/s."""
    w = 2 * np.pi * 0.5

    def f(t):
        return np.array([[0.1 * np.sin(w * t), 0.05 * np.cos(w * t), 1.0], [0.0, 0.0, 0.0]])
    ts = _knots(60)
    samples = _samples(ts, f)
    worst_p = worst_v = 0.0
    for t in np.linspace(ts[2], ts[-3], 2000):
        r = interpolate(samples, int(t * 1e9), 0)
        tt = int(t * 1e9) / 1e9
        worst_p = max(worst_p, float(np.abs(r.values - f(tt)).max()))
        v = np.array([[0.1 * w * np.cos(w * tt), -0.05 * w * np.sin(w * tt), 0.0], [0.0, 0.0, 0.0]])
        worst_v = max(worst_v, float(np.abs(r.rates - v).max()))
    assert worst_p < 1e-3
    assert worst_v < 1e-2


def test_extrapolation_is_linear_with_the_end_tangent_then_holds() -> None:
    ts = _knots(6)
    samples = _samples(ts, _quad)
    last = samples[-1].t_ns
    limit = 50_000_000
    end = interpolate(samples, last, limit)
    assert not end.extrapolated and end.rates == pytest.approx(_dquad(last / 1e9), abs=1e-7)
    ahead = interpolate(samples, last + 30_000_000, limit)
    assert ahead.extrapolated
    assert ahead.values == pytest.approx(end.values + end.rates * 0.03, abs=1e-12)
    assert ahead.rates == pytest.approx(end.rates)
    far = interpolate(samples, last + 400_000_000, limit)
    assert far.extrapolated and far.values == pytest.approx(end.values + end.rates * 0.05, abs=1e-12)
    assert not far.rates.any()


def test_before_the_oldest_sample_and_single_sample_hold() -> None:
    samples = _samples(_knots(3), _quad)
    early = interpolate(samples, samples[0].t_ns - 10_000_000, 100_000_000)
    assert early.values == pytest.approx(samples[0].values) and not early.rates.any()
    one = interpolate(samples[:1], samples[0].t_ns + 10_000_000, 100_000_000)
    assert one.values == pytest.approx(samples[0].values) and not one.rates.any() and one.extrapolated
    assert interpolate([], 0, 0) is None


def test_missing_rows_are_nan_at_the_bracket_and_fall_back_to_the_secant_beyond() -> None:
    ts = _knots(5)
    full = _samples(ts, _quad)
    # row "b" missing in sample 1: brackets [1, 2] lose it, bracket [2, 3] keeps it with a secant tangent
    partial = Sample(full[1].t_ns, ("a",), full[1].values[:1], np.ones(1))
    samples = [full[0], partial, full[2], full[3], full[4]]
    mid12 = interpolate(samples, (full[1].t_ns + full[2].t_ns) // 2, 0)
    assert np.isfinite(mid12.values[0]).all() and np.isnan(mid12.values[1]).all()
    mid23 = interpolate(samples, (full[2].t_ns + full[3].t_ns) // 2, 0)
    assert np.isfinite(mid23.values).all() and np.isfinite(mid23.rates).all()
