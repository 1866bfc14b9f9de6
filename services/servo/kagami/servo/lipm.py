"""A first balance step on the linear inverted pendulum (LIPM; paper Sec. VIII: the lower body's
balance controller treats the robot as an inverted pendulum with the upper body as a lumped mass).
UNFINISHED: pure functions with tests, not wired into the servo (no leg commands come from it yet).

The model (Kajita et al. 2001): the centre of mass c at constant height z_c above the ground, the
ground reaction through the zero-moment point p on the ground:

```
c_xy'' = omega^2 (c_xy - p),       omega = sqrt(g / z_c)                         (LIPM)
p      = c_xy - c_xy'' / omega^2                                                 (ZMP of a motion)
xi     = c_xy + c_xy' / omega                                                    (divergent component,
xi'    = omega (xi - p)                                                           capture point)
```

:func:`balance_step` is a DCM tracker (Englsberger et al. 2015): it asks for the ZMP
``p = xi_ref + (1 + k / omega) (xi - xi_ref)``, which makes ``xi - xi_ref`` decay as exp(-k t),
and clamps it into the support polygon shrunk by a margin (a ZMP outside the feet cannot happen:
the feet would tip). The CoM acceleration that ZMP implies follows from the LIPM. The support
polygon is the convex hull of the soles' contact corners on the ground (:func:`support_polygon`).
The CoM comes from Pinocchio on the whole-body model (:func:`whole_body_com`).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

GRAVITY = 9.81


def support_polygon(points: np.ndarray) -> np.ndarray:
    """Convex hull (counter-clockwise, no repeated first vertex) of ground points (N x 2, or N x 3:
    z ignored), by Andrew's monotone chain. ValueError for fewer than 3 non-collinear points."""
    p = np.asarray(points, float)
    if p.ndim != 2 or p.shape[1] not in (2, 3) or not np.all(np.isfinite(p)):
        raise ValueError("support points must be N x 2 (or N x 3) finite numbers")
    pts = sorted({(float(x), float(y)) for x, y in p[:, :2]})

    def cross(o, a, b) -> float:
        return (a[0] - o[0]) * (b[1] - o[1]) - (a[1] - o[1]) * (b[0] - o[0])

    lower: list[tuple[float, float]] = []
    for q in pts:
        while len(lower) >= 2 and cross(lower[-2], lower[-1], q) <= 0:
            lower.pop()
        lower.append(q)
    upper: list[tuple[float, float]] = []
    for q in reversed(pts):
        while len(upper) >= 2 and cross(upper[-2], upper[-1], q) <= 0:
            upper.pop()
        upper.append(q)
    hull = np.array(lower[:-1] + upper[:-1])
    if len(hull) < 3:
        raise ValueError("the support points span no area (a line or a point): no support polygon")
    return hull


def margin(polygon: np.ndarray, point: np.ndarray) -> float:
    """Signed distance (m) from ``point`` (x, y) to the polygon's boundary: > 0 inside, < 0 outside."""
    poly = np.asarray(polygon, float)
    x = np.asarray(point, float)[:2]
    a, b = poly, np.roll(poly, -1, axis=0)
    edge = b - a
    t = np.clip(np.einsum("ij,ij->i", x - a, edge) / np.einsum("ij,ij->i", edge, edge), 0.0, 1.0)
    dist = float(np.min(np.linalg.norm(a + t[:, None] * edge - x, axis=1)))
    inside = bool(np.all(edge[:, 0] * (x[1] - a[:, 1]) - edge[:, 1] * (x[0] - a[:, 0]) >= 0))
    return dist if inside else -dist


def clamp_to_polygon(polygon: np.ndarray, point: np.ndarray, inset: float = 0.0) -> np.ndarray:
    """The point of the polygon shrunk by ``inset`` (m) nearest to ``point``: the point itself when
    it is at least ``inset`` inside. The shrunk convex polygon is the set {y : n_i . y >= o_i} of the
    edges' inward half-planes moved by ``inset``; the nearest point of it lies at ``point``, on one
    edge line (a projection) or at two lines' crossing: the nearest feasible of these candidates is
    exact. ValueError when the inset leaves nothing."""
    poly = np.asarray(polygon, float)
    edge = np.roll(poly, -1, axis=0) - poly
    normal = np.stack([-edge[:, 1], edge[:, 0]], axis=1) / np.linalg.norm(edge, axis=1)[:, None]  # inward
    offset = np.einsum("ij,ij->i", normal, poly) + inset
    x = np.asarray(point, float)[:2]
    slack = normal @ x - offset
    if np.all(slack >= 0):
        return x.copy()
    candidates = [x - slack[:, None] * normal]  # projections onto each edge line
    i, j = np.triu_indices(len(poly), 1)
    det = normal[i, 0] * normal[j, 1] - normal[i, 1] * normal[j, 0]
    ok = np.abs(det) > 1e-12
    i, j, det = i[ok], j[ok], det[ok]
    corners = np.stack([(offset[i] * normal[j, 1] - offset[j] * normal[i, 1]) / det,
                        (normal[i, 0] * offset[j] - normal[j, 0] * offset[i]) / det], axis=1)
    candidates.append(corners)
    cand = np.vstack(candidates)
    feasible = np.all(cand @ normal.T - offset >= -1e-9, axis=1)
    if not np.any(feasible):
        raise ValueError(f"an inset of {inset} m leaves nothing of the support polygon")
    cand = cand[feasible]
    return cand[np.argmin(np.linalg.norm(cand - x, axis=1))]


def zmp(com: np.ndarray, com_acc: np.ndarray, height: float, g: float = GRAVITY) -> np.ndarray:
    """The LIPM's ZMP (x, y) of a CoM motion: c - c'' / omega^2 (module doc)."""
    if not height > 0:
        raise ValueError(f"CoM height must be positive, got {height}")
    return np.asarray(com, float)[:2] - np.asarray(com_acc, float)[:2] * height / g


def capture_point(com: np.ndarray, com_vel: np.ndarray, height: float, g: float = GRAVITY) -> np.ndarray:
    """The divergent component of motion xi = c + c' / omega (x, y)."""
    if not height > 0:
        raise ValueError(f"CoM height must be positive, got {height}")
    return np.asarray(com, float)[:2] + np.asarray(com_vel, float)[:2] / np.sqrt(g / height)


@dataclass(frozen=True)
class BalanceGains:
    """``k``: DCM error decay rate (1/s); ``inset``: how far inside the support polygon's edge the
    ZMP is kept (m)."""

    k: float = 3.0
    inset: float = 0.02

    def __post_init__(self) -> None:
        if not (np.isfinite(self.k) and self.k > 0 and np.isfinite(self.inset) and self.inset >= 0):
            raise ValueError("balance gains: k > 0 and inset >= 0, finite")


@dataclass(frozen=True, eq=False)
class BalanceStep:
    """One step's output: the ZMP asked for, the CoM acceleration it implies (x, y), whether the
    polygon limited it, and the CoM's and capture point's margins inside the polygon (m)."""

    zmp: np.ndarray
    com_acc: np.ndarray
    clamped: bool
    com_margin: float
    capture_margin: float


def balance_step(com: np.ndarray, com_vel: np.ndarray, com_ref: np.ndarray, polygon: np.ndarray,
                 gains: BalanceGains = BalanceGains(), g: float = GRAVITY) -> BalanceStep:
    """The DCM tracker of the module doc: the ZMP that brings the capture point to the reference's
    (a standing reference: xi_ref = c_ref), kept ``inset`` inside the polygon. ``com`` is (x, y, z)
    with z the height above the ground."""
    c = np.asarray(com, float)
    v = np.asarray(com_vel, float)
    if c.shape != (3,) or v.shape[0] < 2 or not (np.all(np.isfinite(c)) and np.all(np.isfinite(v))):
        raise ValueError("CoM position must be (x, y, z) and velocity (x, y[, z]), finite")
    height = float(c[2])
    omega = np.sqrt(g / height) if height > 0 else np.nan
    if not np.isfinite(omega):
        raise ValueError(f"CoM height must be positive, got {height}")
    xi = capture_point(c, v, height, g)
    xi_ref = np.asarray(com_ref, float)[:2]
    wanted = xi_ref + (1.0 + gains.k / omega) * (xi - xi_ref)
    p = clamp_to_polygon(polygon, wanted, gains.inset)
    return BalanceStep(zmp=p, com_acc=omega ** 2 * (c[:2] - p), clamped=bool(np.linalg.norm(p - wanted) > 1e-12),
                       com_margin=margin(polygon, c[:2]), capture_margin=margin(polygon, xi))


def whole_body_com(model, data, q: np.ndarray) -> np.ndarray:
    """The whole body's CoM (world frame) from Pinocchio: ``model`` built from the URDF with a free
    flyer (``pin.buildModelFromUrdf(urdf, pin.JointModelFreeFlyer())``), ``q`` its configuration
    (base position, base quaternion x, y, z, w, then the joints in the model's order)."""
    import pinocchio as pin

    return np.asarray(pin.centerOfMass(model, data, np.asarray(q, float)), float).copy()
