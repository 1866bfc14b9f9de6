"""The keypoint predictor (kagami.sync.predict) and sync's --predict mode: polynomial motion is
predicted exactly, predictions are bounded in time and speed, and an irregular stream falls back
to today's interpolation at now - delay."""

from __future__ import annotations

import numpy as np
import pytest

from kagami.protocol import BodyKeypoints, Header
from kagami.sync.core import Synchronizer, SyncSettings
from kagami.sync.interpolate import Sample, interpolate
from kagami.sync.predict import PredictSettings, predict, regular
from kagami.sync.service import SyncConfig, settings

MS = 1_000_000
T0 = 1_000_000_000_000
W0 = 1_700_000_000_000_000_000
PERIOD = 71 * MS  # 14 Hz


def quadratic(t: float) -> np.ndarray:
    """Two keypoints under constant acceleration (t in s)."""
    return np.array([[0.3 + 0.5 * t - 0.8 * t * t, 0.1 - 0.2 * t, 1.0 + 0.4 * t * t],
                     [-0.2 * t, 0.25 + 0.3 * t * t, 0.9]])


def velocity(t: float) -> np.ndarray:
    return np.array([[0.5 - 1.6 * t, -0.2, 0.8 * t], [-0.2, 0.6 * t, 0.0]])


def samples(times_ns: list[int], f=quadratic) -> list[Sample]:  # noqa: ANN001
    return [Sample(t, ("a", "b"), f((t - T0) / 1e9), np.ones(2)) for t in times_ns]


def regular_times(n: int = 6, period: int = PERIOD) -> list[int]:
    return [T0 + k * period for k in range(n)]


@pytest.mark.parametrize("ahead_ms", [0, 20, 71, 140])
def test_constant_acceleration_is_predicted_exactly(ahead_ms: int) -> None:
    times = regular_times()
    target = times[-1] + ahead_ms * MS
    out = predict(samples(times), target, PredictSettings(max_speed_mps=10.0))
    assert out is not None and out.extrapolated == (ahead_ms > 0)
    t = (target - T0) / 1e9
    assert np.allclose(out.values, quadratic(t), atol=1e-9)
    assert np.allclose(out.rates, velocity(t), atol=1e-9)
    assert out.newest.t_ns == times[-1]


def test_order_one_is_exact_on_constant_velocity_and_not_on_acceleration() -> None:
    def line(t: float) -> np.ndarray:
        return np.array([[0.1 + 0.4 * t, -0.3 * t, 1.0], [0.0, 0.2, 0.9 + 0.1 * t]])
    times = regular_times()
    s = PredictSettings(order=1, samples=3, max_speed_mps=10.0)
    target = times[-1] + 60 * MS
    out = predict(samples(times, line), target, s)
    assert out is not None and np.allclose(out.values, line((target - T0) / 1e9), atol=1e-9)
    curved = predict(samples(times), target, s)
    assert curved is not None
    assert not np.allclose(curved.values, quadratic((target - T0) / 1e9), atol=1e-3)  # order 1 cannot bend


def test_beyond_the_horizon_the_prediction_holds() -> None:
    times = regular_times()
    s = PredictSettings(horizon_s=0.05, max_speed_mps=10.0)
    at_horizon = predict(samples(times), times[-1] + 50 * MS, s)
    far = predict(samples(times), times[-1] + 400 * MS, s)
    assert at_horizon is not None and far is not None
    assert np.allclose(far.values, at_horizon.values)  # no further than the horizon
    assert np.allclose(far.values, quadratic((times[-1] + 50 * MS - T0) / 1e9), atol=1e-9)
    assert np.all(far.rates == 0.0) and far.extrapolated


def test_speed_and_displacement_are_bounded() -> None:
    def fast(t: float) -> np.ndarray:  # 5 m/s along x, accelerating
        return np.array([[5.0 * t + 20.0 * t * t, 0.0, 1.0], [0.0, 0.0, 1.0]])
    times = regular_times()
    s = PredictSettings(max_speed_mps=2.0)
    ahead = 0.1
    out = predict(samples(times, fast), times[-1] + int(ahead * 1e9), s)
    assert out is not None
    assert np.linalg.norm(out.rates[0]) == pytest.approx(2.0)
    base = fast((times[-1] - T0) / 1e9)[0]  # the fit is exact here: its value at the newest sample
    assert np.linalg.norm(out.values[0] - base) == pytest.approx(2.0 * ahead)
    assert np.allclose(out.values[1], [0.0, 0.0, 1.0]) and np.allclose(out.rates[1], 0.0)  # a still point stays


def test_irregular_streams_are_not_predicted() -> None:
    s = PredictSettings()
    times = regular_times()
    assert predict(samples(times[:3]), times[2] + 10 * MS, s) is None  # too few samples
    gap = times[:4] + [times[3] + 3 * PERIOD]  # a lost frame or two: one interval three times the others
    assert predict(samples(gap), gap[-1] + 10 * MS, s) is None
    slow = regular_times(period=200 * MS)  # a 5 Hz stream (dropouts): too sparse to extrapolate
    assert predict(samples(slow), slow[-1] + 10 * MS, s) is None
    uneven = [T0, T0 + 60 * MS, T0 + 150 * MS, T0 + 158 * MS, T0 + 230 * MS]  # a late frame, the next close behind
    assert regular((np.array(uneven) - T0) / 1e9, s)
    out = predict(samples(uneven), uneven[-1] + 50 * MS, PredictSettings(max_speed_mps=10.0))
    assert out is not None and np.allclose(out.values, quadratic((uneven[-1] + 50 * MS - T0) / 1e9), atol=1e-9)


def test_a_keypoint_missing_from_a_fitted_sample_is_omitted() -> None:
    times = regular_times()
    ss = samples(times)
    ss[-2] = Sample(ss[-2].t_ns, ("a",), ss[-2].values[:1], np.ones(1))  # "b" absent from one sample
    out = predict(ss, times[-1] + 30 * MS, PredictSettings(max_speed_mps=10.0))
    assert out is not None
    assert np.isfinite(out.values[0]).all() and np.isnan(out.values[1]).all()


@pytest.mark.parametrize("kwargs", [dict(order=3), dict(order=2, samples=2), dict(horizon_s=0.0),
                                    dict(max_speed_mps=-1.0), dict(max_gap_s=0.0)])
def test_bad_settings_are_refused(kwargs: dict) -> None:
    with pytest.raises(ValueError):
        PredictSettings(**kwargs)


def _kp(seq: int, t: int) -> BodyKeypoints:
    p = quadratic((t - T0) / 1e9)
    return BodyKeypoints(header=Header(source="perception", seq=seq, stamp_ns=t, wall_ns=W0 + (t - T0)),
                         names=["a", "b"], points=p.tolist(), confidence=[1.0, 1.0])


def test_synchronizer_predicts_now_plus_lead() -> None:
    sync = Synchronizer(SyncSettings(predict=True, predict_lead_s=0.02, predict_max_speed_mps=10.0))
    times = regular_times()
    for k, t in enumerate(times):
        sync.on_keypoints(_kp(k, t), t + MS, W0 + (t - T0) + MS)
    now = times[-1] + 40 * MS
    f = sync.build(now)
    assert f.target_ns == now + 20 * MS and f.body is not None and f.extrapolated
    t = (now + 20 * MS - T0) / 1e9
    assert np.allclose(f.body.values, quadratic(t), atol=1e-9)
    assert np.allclose(f.body.rates, velocity(t), atol=1e-9)
    assert sync.counters()["body_predicted"] == 1


def test_synchronizer_falls_back_to_interpolation_on_an_irregular_stream() -> None:
    delay = 0.1
    sync = Synchronizer(SyncSettings(predict=True, delay_s=delay))
    times = regular_times(4) + [T0 + 3 * PERIOD + 3 * PERIOD]  # a gap before the newest sample
    for k, t in enumerate(times):
        sync.on_keypoints(_kp(k, t), t + MS, W0 + (t - T0) + MS)
    now = times[-1] + 10 * MS
    f = sync.build(now)
    ref = interpolate(samples(times), now - int(delay * 1e9), int(0.1 * 1e9))
    assert f.body is not None and ref is not None
    assert np.allclose(f.body.values, ref.values) and np.allclose(f.body.rates, ref.rates)
    assert f.target_ns == now  # the frame's time keeps moving forward; only the body part waits
    assert sync.counters()["body_predict_fallbacks"] == 1


def test_prediction_is_off_by_default_and_its_options_are_validated() -> None:
    assert Synchronizer(SyncSettings()).predictor is None
    with pytest.raises(ValueError, match="--predict"):
        settings(SyncConfig(core=SyncSettings(predict=True, predict_order=5)))
    with pytest.raises(ValueError, match="--predict-lead-s"):
        settings(SyncConfig(core=SyncSettings(predict=True, predict_lead_s=-0.1)))


def test_a_new_sample_is_cross_faded_in_without_a_step() -> None:
    def wave(t: float) -> np.ndarray:  # not a polynomial: each new sample changes the fit
        return np.array([[0.2 * np.sin(2 * np.pi * 1.5 * t), 0.0, 1.0], [0.0, 0.1 * np.cos(5.0 * t), 0.9]])
    times = regular_times(7)
    ss = samples(times, wave)
    lead = 30 * MS
    arrive = times[-1]
    for blend, bound in ((0.05, 1e-6), (0.0, None)):
        s = PredictSettings(blend_s=blend, max_speed_mps=10.0)
        before = predict(ss[:-1], arrive + lead, s, now_ns=arrive - 1)  # the last frame built without it
        after = predict(ss, arrive + lead, s, now_ns=arrive)  # the first frame built with it
        assert before is not None and after is not None
        step = float(np.abs(after.values - before.values).max())
        if bound is not None:
            assert step < bound
            done = predict(ss, arrive + lead + 60 * MS, s, now_ns=arrive + 60 * MS)  # past the blend: the new fit
            assert done is not None
            new_only = predict(ss, arrive + lead + 60 * MS, PredictSettings(blend_s=0.0, max_speed_mps=10.0))
            assert new_only is not None and np.allclose(done.values, new_only.values)
        else:
            assert step > 1e-3  # switched at once: the target steps
