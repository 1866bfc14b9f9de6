"""Sensor model: each parameter by its defining property; identity when all are zero."""

from __future__ import annotations

import numpy as np
import pytest

from kagami.perception.sensor import SensorModel, SensorParams

TRUTH = np.arange(27, dtype=float).reshape(9, 3) / 10.0


def test_zero_parameters_are_the_identity():
    m = SensorModel()
    for _ in range(50):
        r = m.apply(TRUTH)
        assert r is not None
        np.testing.assert_array_equal(r.points, TRUTH)
        np.testing.assert_array_equal(r.confidence, 1.0)
    assert m.sample_time(3.0) == 3.0


def test_noise_has_the_requested_standard_deviation_and_zero_mean():
    m = SensorModel(SensorParams(noise_m=0.01, seed=3))
    err = np.stack([m.apply(TRUTH).points - TRUTH for _ in range(2000)])
    assert err.std() == pytest.approx(0.01, rel=0.03)
    assert abs(err.mean()) < 3 * 0.01 / np.sqrt(err.size)


def test_frame_dropout_rate():
    m = SensorModel(SensorParams(dropout=0.2, seed=1))
    lost = sum(m.apply(TRUTH) is None for _ in range(5000))
    assert lost / 5000 == pytest.approx(0.2, abs=0.02)
    assert m.frames_dropped == lost


def test_point_dropout_holds_last_value_with_zero_confidence():
    m = SensorModel(SensorParams(point_dropout=0.3, seed=2))
    prev = m.apply(TRUTH).points
    zeros = total = 0
    for k in range(1, 400):
        r = m.apply(TRUTH + k)
        lost = r.confidence == 0.0
        np.testing.assert_array_equal(r.points[lost], prev[lost])  # held, not made up
        np.testing.assert_array_equal(r.points[~lost], (TRUTH + k)[~lost])
        assert set(np.unique(r.confidence)) <= {0.0, 1.0}
        zeros += lost.sum()
        total += lost.size
        prev = r.points
    assert zeros / total == pytest.approx(0.3, abs=0.03)


def test_latency_shifts_the_sampled_instant():
    assert SensorModel(SensorParams(latency_s=0.12)).sample_time(5.0) == pytest.approx(4.88)


def test_same_seed_same_readings():
    a, b = (SensorModel(SensorParams(noise_m=0.02, point_dropout=0.1, seed=9)) for _ in range(2))
    for _ in range(20):
        np.testing.assert_array_equal(a.apply(TRUTH).points, b.apply(TRUTH).points)


@pytest.mark.parametrize("kw", [{"noise_m": -1.0}, {"dropout": 1.5}, {"point_dropout": float("nan")},
                                {"latency_s": float("inf")}])
def test_invalid_parameters_rejected(kw):
    with pytest.raises(ValueError):
        SensorParams(**kw)
