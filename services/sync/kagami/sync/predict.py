"""Prediction of a keypoint stream past its newest sample (issue 20: predict rather than wait).

Sync's default builds frames for ``now − delay`` (0.1 s) so every target is *interpolated*
between two samples (:mod:`.interpolate`); the robot's hand then trails the human's by that delay
on top of the sensor's and the servo's. With prediction on, the body part of a frame is built for
``now + lead`` instead: each keypoint's last ``samples`` samples are fitted by least squares with a
polynomial of degree ``order`` in time (2: constant acceleration over the fit window; 1: constant
velocity), and the fit is evaluated at the target time, its derivative giving the desired velocity
v_d (paper Eqs. 1–5). Bounds keep a prediction from running away:

* **horizon**: at most ``horizon_s`` past the newest sample; beyond it the prediction holds the
  value at the horizon with velocity 0 (as :func:`.interpolate._extrapolate` does);
* **speed**: the predicted velocity is scaled down to ``max_speed_mps`` per keypoint (3-D norm),
  and the displacement from the fit's value at the newest sample to the prediction is at most
  ``max_speed_mps × ahead`` — a polynomial that curls up at a stop cannot fling the hand away;
* **regular streams only**: :func:`predict` returns None — the caller falls back to today's
  interpolation at ``now − delay`` — while fewer than ``samples`` samples are buffered or an
  interval between the fitted samples exceeds ``max_gap_s`` (a lost frame at 14 Hz; a stream with
  dropouts is not predicted). Uneven spacing alone is no reason: the fit uses each sample's own
  stamp (a loaded publisher's late frame and the next one close behind it are both real samples).

**No steps when a sample arrives**: a new sample changes the fit, and switching to it at once would
step the target (a jerk the servo's momentum observer can mistake for a contact). For ``blend_s``
after the newest sample (measured on the local clock: ``now`` minus its time) the prediction
cross-fades, with a smoothstep weight w, from the previous fit (the same samples less the newest)
to the new one: ``p = (1 − w) p_old + w p_new``, ``v = (1 − w) v_old + w v_new + ẇ (p_new − p_old)``
— continuous in position at the switch, as a frame built just before it had ``p_old``.

A keypoint missing (NaN) in any fitted sample is NaN in the result (the caller omits it, retarget
holds it), as in :mod:`.interpolate`. Pure numpy, no Zenoh.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from .interpolate import Interpolated, Sample


@dataclass(frozen=True)
class PredictSettings:
    """The predictor's bounds (see the module docstring); sync's ``--predict-*`` options."""

    horizon_s: float = 0.15
    max_speed_mps: float = 2.0
    samples: int = 4
    order: int = 2
    max_gap_s: float = 0.12
    blend_s: float = 0.03

    def __post_init__(self) -> None:
        if self.order not in (1, 2):
            raise ValueError(f"prediction order must be 1 or 2, got {self.order}")
        if not self.blend_s >= 0:
            raise ValueError(f"prediction blend_s must not be negative, got {self.blend_s}")
        if self.samples < self.order + 1:
            raise ValueError(f"a degree-{self.order} fit needs at least {self.order + 1} samples, got {self.samples}")
        for name in ("horizon_s", "max_speed_mps", "max_gap_s"):
            if not getattr(self, name) > 0:
                raise ValueError(f"prediction {name} must be positive, got {getattr(self, name)}")


def regular(t_s: np.ndarray, s: PredictSettings) -> bool:
    """Whether sample times ``t_s`` (increasing, s) are regular enough to predict from."""
    d = np.diff(t_s)
    return bool(np.all(d > 0) and np.all(d <= s.max_gap_s))


def fit_basis(t_s: np.ndarray, order: int) -> np.ndarray:
    """The least-squares operator C (order+1 × n): coefficients c = C @ values of the polynomial
    c_0 + c_1 t + c_2 t² closest to the values at times ``t_s``."""
    a = np.vander(t_s, order + 1, increasing=True)
    return np.linalg.pinv(a)


def predict(samples: Sequence[Sample], target_ns: int, s: PredictSettings, now_ns: int | None = None
            ) -> Interpolated | None:
    """The keypoints at ``target_ns`` (past the newest sample) predicted from the newest
    ``s.samples`` samples, or None when the stream is not regular enough (fall back). ``now_ns``:
    the local time the frame is built (the cross-fade's clock; None: no cross-fade)."""
    buf = list(samples)
    new = _fit(buf, target_ns, s)
    if new is None:
        return None
    pos, vel = new
    since = (now_ns - buf[-1].t_ns) / 1e9 if now_ns is not None else s.blend_s
    if s.blend_s > 0 and since < s.blend_s:
        old = _fit(buf[:-1], target_ns, s, names=buf[-1].names)
        if old is not None:
            x = max(since, 0.0) / s.blend_s
            w, dw = x * x * (3 - 2 * x), 6 * x * (1 - x) / s.blend_s
            vel = (1 - w) * old[1] + w * vel + dw * (pos - old[0])
            pos = (1 - w) * old[0] + w * pos
    newest = buf[-1]
    return Interpolated(newest.names, pos, vel, newest.weights, target_ns > newest.t_ns, newest)


def _fit(buf: list[Sample], target_ns: int, s: PredictSettings, names: tuple[str, ...] | None = None
         ) -> tuple[np.ndarray, np.ndarray] | None:
    """Position and velocity at ``target_ns`` of the bounded fit to the newest ``s.samples`` of
    ``buf`` (rows in the order ``names``, default the newest sample's), or None (irregular)."""
    if len(buf) < s.samples:
        return None
    window = buf[-s.samples:]
    newest = window[-1]
    t = np.array([(x.t_ns - newest.t_ns) / 1e9 for x in window])
    if not regular(t, s):
        return None
    names = names or newest.names
    values = np.stack([x.aligned(names)[0] for x in window])  # n x rows x cols
    coef = np.tensordot(fit_basis(t, s.order), values, axes=(1, 0))  # (order+1) x rows x cols
    ahead = (target_ns - newest.t_ns) / 1e9
    h = min(max(ahead, 0.0), s.horizon_s)
    powers = h ** np.arange(s.order + 1)
    dpowers = np.arange(s.order + 1) * np.concatenate([[0.0], powers[:-1]])
    pos = np.tensordot(powers, coef, axes=(0, 0))
    vel = np.tensordot(dpowers, coef, axes=(0, 0))
    pos, vel = bound_speed(coef[0], pos, vel, h, s.max_speed_mps)
    if ahead > s.horizon_s:
        vel = np.zeros_like(vel)  # held at the horizon
    return pos, vel


def bound_speed(base: np.ndarray, pos: np.ndarray, vel: np.ndarray, ahead_s: float, max_speed: float
                ) -> tuple[np.ndarray, np.ndarray]:
    """Scale each row's velocity to at most ``max_speed`` and its displacement from ``base`` (the
    fit at the newest sample) to at most ``max_speed × ahead_s`` (rows: 3-D points or any vector)."""
    speed = np.linalg.norm(vel, axis=-1, keepdims=True)
    vel = vel * np.minimum(1.0, max_speed / np.maximum(speed, 1e-12))
    d = pos - base
    dist = np.linalg.norm(d, axis=-1, keepdims=True)
    reach = max_speed * ahead_s
    return base + d * np.minimum(1.0, reach / np.maximum(dist, 1e-12)), vel
