"""Motion lag: how far (in time) the robot's hand trails the human's, and how well it follows.

Pure numpy, no Zenoh. Inputs are two trajectories of one point in one frame: the human's hand
``h(t)`` (its source's clock: when the hand was there) and the robot's hand ``r(t)`` (forward
kinematics of the measured joint state, at the time the joints were there). The lag ``τ`` is the
shift that best aligns them, ``r(t) ≈ h(t − τ)``:

* :func:`best_shift` — over one window, the shift maximizing the normalized cross-correlation of
  the mean-removed 3-D signals, ``c(τ) = Σ_t ⟨r(t) − r̄, h(t − τ) − h̄_τ⟩ / (‖r − r̄‖ ‖h_τ − h̄_τ‖)``,
  on a uniform grid, refined between grid points by the parabola through the peak and its two
  neighbours (a pure delay of a smooth signal gives back the delay);
* :func:`window_lags` — :func:`best_shift` over sliding windows (windows where the human hardly
  moves are skipped: a still hand has no lag), with the residual ``|r(t) − h(t − τ)|`` after the
  shift;
* :func:`motion_stops` and :func:`overshoot` — where the human's hand comes to rest, and how far
  the robot's hand then passes its own resting position along the direction it was moving.

:func:`natural_spline` resamples the sparse human samples (14–30 Hz) on a dense grid.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np


def natural_spline(t: np.ndarray, x: np.ndarray, grid: np.ndarray) -> np.ndarray:
    """The natural cubic spline through (t[i], x[i]) (x: n or n x d), evaluated at ``grid`` (clamped
    to [t[0], t[-1]]). Second derivatives M solve the tridiagonal system
    h[i-1] M[i-1] + 2 (h[i-1] + h[i]) M[i] + h[i] M[i+1] = 6 (Δ[i] − Δ[i-1]), M[0] = M[n-1] = 0."""
    t = np.asarray(t, float)
    x = np.asarray(x, float)
    flat = x.ndim == 1
    x = x[:, None] if flat else x
    n = len(t)
    if n < 2 or np.any(np.diff(t) <= 0):
        raise ValueError("natural_spline needs at least 2 strictly increasing knots")
    h = np.diff(t)
    slope = np.diff(x, axis=0) / h[:, None]
    m = np.zeros_like(x)
    if n > 2:
        a = np.zeros((n - 2, n - 2))
        idx = np.arange(n - 2)
        a[idx, idx] = 2.0 * (h[:-1] + h[1:])
        a[idx[1:], idx[:-1]] = h[1:-1]
        a[idx[:-1], idx[1:]] = h[1:-1]
        m[1:-1] = np.linalg.solve(a, 6.0 * np.diff(slope, axis=0))
    g = np.clip(np.asarray(grid, float), t[0], t[-1])
    k = np.clip(np.searchsorted(t, g, side="right") - 1, 0, n - 2)
    hk = h[k][:, None]
    u = (g - t[k])[:, None]
    w = (t[k + 1] - g)[:, None]
    out = (m[k] * w**3 + m[k + 1] * u**3) / (6 * hk) + (x[k] / hk - m[k] * hk / 6) * w \
        + (x[k + 1] / hk - m[k + 1] * hk / 6) * u
    return out[:, 0] if flat else out


def resample(t: np.ndarray, x: np.ndarray, grid: np.ndarray) -> np.ndarray:
    """Piecewise-linear resampling of x (n x d) at ``grid`` (dense signals such as 200 Hz states)."""
    x = np.asarray(x, float)
    return np.stack([np.interp(grid, t, x[:, j]) for j in range(x.shape[1])], axis=1)


def best_shift(h: np.ndarray, r: np.ndarray, dt: float, lo: int, hi: int) -> tuple[float, float]:
    """Shift (s) maximizing the normalized cross-correlation of r against h shifted back.

    ``h``: the human signal on the grid, n + hi − lo samples, where ``h[k + hi]`` is at the time of
    ``r[k]`` (so shift ``j`` samples compares ``r[k]`` with ``h[k + hi − j]``); ``r``: n x d; the
    shifts searched are ``lo .. hi`` samples (``lo`` may be negative: a robot ahead of the human).
    Returns (shift in s, peak correlation)."""
    n = len(r)
    if len(h) != n + hi - lo or hi <= lo:
        raise ValueError("h must hold n + hi - lo samples and hi > lo")
    rc = r - r.mean(axis=0)
    rn = np.sqrt((rc * rc).sum())
    shifts = np.arange(lo, hi + 1)
    c = np.full(len(shifts), -np.inf)
    for i, j in enumerate(shifts):
        seg = h[hi - j:hi - j + n]
        sc = seg - seg.mean(axis=0)
        sn = np.sqrt((sc * sc).sum())
        if rn > 0 and sn > 0:
            c[i] = float((rc * sc).sum()) / (rn * sn)
    i = int(np.argmax(c))
    frac = 0.0
    if 0 < i < len(c) - 1 and np.isfinite(c[i - 1]) and np.isfinite(c[i + 1]):
        den = c[i - 1] - 2 * c[i] + c[i + 1]
        if den < 0:
            frac = float(np.clip(0.5 * (c[i - 1] - c[i + 1]) / den, -0.5, 0.5))
    return (shifts[i] + frac) * dt, float(c[i])


@dataclass(frozen=True)
class WindowLag:
    """One window's lag (s), peak correlation, and residual distances after the shift (m)."""

    start: float
    lag: float
    correlation: float
    residual: np.ndarray


def window_lags(grid: np.ndarray, h: np.ndarray, r: np.ndarray, *, window_s: float = 2.0, hop_s: float = 0.5,
                min_lag_s: float = -0.2, max_lag_s: float = 0.5, min_motion_m: float = 0.02,
                min_correlation: float = 0.5, valid: np.ndarray | None = None) -> list[WindowLag]:
    """Lags over sliding windows of a uniform ``grid`` on which both ``h`` and ``r`` (n x 3) are
    sampled. A window is skipped when the human's hand moves less than ``min_motion_m`` (RMS
    distance from its mean), the peak correlation is below ``min_correlation``, or the best shift
    lies on the edge of [``min_lag_s``, ``max_lag_s``] (the true lag is outside the search), or
    ``valid`` (a mask on the grid, e.g. "the robot was tracking") is False anywhere the window's
    samples or its shifted human samples lie."""
    dt = float(grid[1] - grid[0])
    lo, hi = int(np.floor(min_lag_s / dt)), int(np.ceil(max_lag_s / dt))
    w, hop = int(round(window_s / dt)), max(int(round(hop_s / dt)), 1)
    out: list[WindowLag] = []
    start = max(hi, 0)
    while start + w <= len(grid) and start - hi >= 0 and start + w - lo <= len(grid):
        rw = r[start:start + w]
        hw = h[start - hi:start + w - lo]
        if valid is not None and not valid[start - hi:start + w - lo].all():
            start += hop
            continue
        motion = h[start:start + w]
        spread = float(np.sqrt(((motion - motion.mean(axis=0)) ** 2).sum(axis=1).mean()))
        if spread >= min_motion_m:
            lag, corr = best_shift(hw, rw, dt, lo, hi)
            if corr >= min_correlation and lo * dt < lag < hi * dt:  # a peak at the search edge is no peak
                shifted = resample(grid, h, grid[start:start + w] - lag)
                out.append(WindowLag(float(grid[start]), lag, corr, np.linalg.norm(rw - shifted, axis=1)))
        start += hop
    return out


@dataclass(frozen=True)
class Stop:
    """The human's hand came to rest at ``t`` after moving along unit ``direction``."""

    t: float
    direction: np.ndarray


def motion_stops(grid: np.ndarray, h: np.ndarray, *, moving_mps: float = 0.15, still_mps: float = 0.03,
                 approach_s: float = 0.3, hold_s: float = 0.5) -> list[Stop]:
    """Instants where the hand's speed falls below ``still_mps`` and stays there ``hold_s``, having
    been above ``moving_mps`` within the ``approach_s`` before; the direction is that of the
    displacement over the approach."""
    dt = float(grid[1] - grid[0])
    speed = np.linalg.norm(np.gradient(h, dt, axis=0), axis=1)
    na, nh = int(round(approach_s / dt)), int(round(hold_s / dt))
    out: list[Stop] = []
    i = na
    while i < len(grid) - nh:
        if speed[i] < still_mps and speed[i - 1] >= still_mps and speed[i - na:i].max() >= moving_mps \
                and speed[i:i + nh].max() < still_mps:
            d = h[i] - h[i - na]
            norm = float(np.linalg.norm(d))
            if norm > 0:
                out.append(Stop(float(grid[i]), d / norm))
            i += nh
        else:
            i += 1
    return out


def overshoot(grid: np.ndarray, r: np.ndarray, stop: Stop, *, hold_s: float = 0.5, settle_s: float = 0.1) -> float:
    """How far (m, ≥ 0) the robot's hand passes its own resting position along the stop's
    direction: ``max_t (r(t) − r_rest) · d`` over [stop, stop + hold], with ``r_rest`` the mean
    over the last ``settle_s`` of that interval (a static offset from the human's target is not
    overshoot; a hand that creeps in is 0)."""
    dt = float(grid[1] - grid[0])
    i0 = int(np.searchsorted(grid, stop.t))
    i1 = min(i0 + int(round(hold_s / dt)), len(grid))
    ns = max(int(round(settle_s / dt)), 1)
    if i1 - i0 <= ns:
        return float("nan")
    rest = r[i1 - ns:i1].mean(axis=0)
    return max(0.0, float(((r[i0:i1] - rest) @ stop.direction).max()))
