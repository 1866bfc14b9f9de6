"""Interpolation of buffered samples at a target time, with desired velocities from the
interpolant (paper Section II-A; the velocities are the v_d of Eq. 5, built per Eqs. 1-4).

Between two samples the trajectory is a cubic Hermite segment whose knot tangents are the
derivatives of the parabola through three neighbouring samples (non-uniform spacing allowed):
it passes through every sample, is C1 (position and velocity continuous), and reproduces any
quadratic trajectory exactly, positions and velocities. Past the newest sample it extrapolates
linearly with the end tangent for at most ``max_extrapolation_ns`` and then holds (velocity 0);
before the oldest sample it holds the oldest (velocity 0).

Rows (descriptors) missing from a sample are NaN; a row missing at either end of the bracket is
NaN in the result (the caller omits it), a row missing at a tangent neighbour falls back to the
segment's secant.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np


@dataclass(frozen=True)
class Sample:
    """One buffered input: local time, row names, values (rows x columns) and a row weight."""

    t_ns: int
    names: tuple[str, ...]
    values: np.ndarray
    weights: np.ndarray
    tag: object = None

    def aligned(self, names: tuple[str, ...]) -> tuple[np.ndarray, np.ndarray]:
        """Values and weights in the row order ``names`` (NaN rows for names this sample lacks)."""
        if names == self.names:
            return self.values, self.weights
        index = {n: i for i, n in enumerate(self.names)}
        values = np.full((len(names), self.values.shape[1]), np.nan)
        weights = np.full(len(names), np.nan)
        for r, n in enumerate(names):
            i = index.get(n)
            if i is not None:
                values[r] = self.values[i]
                weights[r] = self.weights[i]
        return values, weights


@dataclass(frozen=True)
class Interpolated:
    """Values and their time derivatives at the target time."""

    names: tuple[str, ...]
    values: np.ndarray
    rates: np.ndarray
    weights: np.ndarray
    extrapolated: bool
    newest: Sample


def parabola_slope(t: Sequence[float], p: Sequence[np.ndarray], at: float) -> np.ndarray:
    """Derivative at ``at`` of the parabola through (t[0], p[0]), (t[1], p[1]), (t[2], p[2])
    (Newton form: p'(τ) = f[0,1] + f[0,1,2] (2τ - t0 - t1))."""
    f01 = (p[1] - p[0]) / (t[1] - t[0])
    f12 = (p[2] - p[1]) / (t[2] - t[1])
    f012 = (f12 - f01) / (t[2] - t[0])
    return f01 + f012 * (2.0 * at - t[0] - t[1])


def hermite(t0: float, t1: float, p0: np.ndarray, p1: np.ndarray, m0: np.ndarray, m1: np.ndarray,
            at: float) -> tuple[np.ndarray, np.ndarray]:
    """Cubic Hermite segment on [t0, t1] with end tangents m0, m1: position and velocity at ``at``."""
    h = t1 - t0
    s = (at - t0) / h
    s2, s3 = s * s, s * s * s
    pos = (2 * s3 - 3 * s2 + 1) * p0 + (s3 - 2 * s2 + s) * h * m0 + (-2 * s3 + 3 * s2) * p1 + (s3 - s2) * h * m1
    vel = ((6 * s2 - 6 * s) * p0 + (3 * s2 - 4 * s + 1) * h * m0 + (-6 * s2 + 6 * s) * p1 + (3 * s2 - 2 * s) * h * m1) / h
    return pos, vel


def _tangent(ts: list[float], ps: list[np.ndarray], i: int, secant: np.ndarray) -> np.ndarray:
    """Tangent at knot ``i``: parabola through i-1, i, i+1 (or the 3 nearest at an end)."""
    n = len(ts)
    if n < 3:
        return secant
    lo = min(max(i - 1, 0), n - 3)
    m = parabola_slope(ts[lo:lo + 3], ps[lo:lo + 3], ts[i])
    return np.where(np.isfinite(m), m, secant)


def interpolate(samples: Sequence[Sample], target_ns: int, max_extrapolation_ns: int) -> Interpolated | None:
    """Values and rates of time-sorted ``samples`` at ``target_ns`` (None when there are none)."""
    if not samples:
        return None
    newest = samples[-1]
    names = newest.names
    if target_ns >= newest.t_ns or len(samples) == 1:
        return _extrapolate(samples, names, target_ns, max_extrapolation_ns)
    if target_ns <= samples[0].t_ns:
        v, w = samples[0].aligned(names)
        return Interpolated(names, v, np.zeros_like(v), w, False, samples[0])
    k = len(samples) - 2
    while samples[k].t_ns > target_ns:
        k -= 1
    lo, hi = max(k - 1, 0), min(k + 3, len(samples))
    window = [samples[i] for i in range(lo, hi)]
    ts = [(s.t_ns - target_ns) / 1e9 for s in window]
    aligned = [s.aligned(names) for s in window]
    ps = [a[0] for a in aligned]
    i0 = k - lo
    p0, p1 = ps[i0], ps[i0 + 1]
    secant = (p1 - p0) / (ts[i0 + 1] - ts[i0])
    m0 = _tangent(ts, ps, i0, secant)
    m1 = _tangent(ts, ps, i0 + 1, secant)
    pos, vel = hermite(ts[i0], ts[i0 + 1], p0, p1, m0, m1, 0.0)
    s = (0.0 - ts[i0]) / (ts[i0 + 1] - ts[i0])
    weights = (1 - s) * aligned[i0][1] + s * aligned[i0 + 1][1]
    return Interpolated(names, pos, vel, weights, False, window[-1])


def _extrapolate(samples: Sequence[Sample], names: tuple[str, ...], target_ns: int,
                 max_extrapolation_ns: int) -> Interpolated:
    """At or past the newest sample: linear continuation with the end tangent, then hold."""
    newest = samples[-1]
    p, w = newest.values, newest.weights
    if len(samples) == 1:
        return Interpolated(names, p, np.zeros_like(p), w, target_ns > newest.t_ns, newest)
    window = [samples[i] for i in range(max(len(samples) - 3, 0), len(samples))]
    ts = [(s.t_ns - newest.t_ns) / 1e9 for s in window]
    ps = [s.aligned(names)[0] for s in window]
    secant = (ps[-1] - ps[-2]) / (ts[-1] - ts[-2])
    m = _tangent(ts, ps, len(ts) - 1, secant)
    m = np.where(np.isfinite(m), m, 0.0)
    ahead = target_ns - newest.t_ns
    if ahead <= 0:
        return Interpolated(names, p, m, w, False, newest)
    if ahead > max_extrapolation_ns:
        return Interpolated(names, p + m * (max_extrapolation_ns / 1e9), np.zeros_like(p), w, True, newest)
    return Interpolated(names, p + m * (ahead / 1e9), m, w, True, newest)
