"""The compiled CCLIK step (``kagami-retarget-native``, C++ on the same Pinocchio and coal libraries).

:class:`NativeCCLIK` is a :class:`~kagami.retarget.cclik.CCLIK` whose :meth:`step` runs in C++
(``services/retarget/native/src/cclik.cpp``): the same equations (Eqs. 1-18), the same safety guard,
in the same order, on the same model and convex geometry, about 2.5 times faster. Everything else
(setup, speech selection and latching, positions, counters) is the Python class's own. The Python
step stays the reference: tests check that both give the same postures on real clips.

:func:`make_solver` picks the backend: ``"native"`` (error when the extension cannot be loaded),
``"python"``, or ``"auto"`` (native when it loads, else Python with a warning; :data:`NATIVE_ERROR`
says why it did not load).
"""

from __future__ import annotations

import logging
import time
from collections.abc import Mapping
from typing import Literal, get_args

import numpy as np

from kagami.robot import Gains
from kagami.robot.model import RobotModel

from .cclik import CCLIK, StepResult, Target
from .collision import NearPairs

Backend = Literal["auto", "native", "python"]
BACKENDS: tuple[str, ...] = get_args(Backend)

try:
    import coal  # noqa: F401  - load the wheels' shared libraries first (the extension links them)
    import pinocchio  # noqa: F401
    from kagami.retarget_native import _cclik

    NATIVE_ERROR: str | None = None
except ImportError as exc:  # pragma: no cover - depends on the installation
    _cclik = None
    NATIVE_ERROR = f"{type(exc).__name__}: {exc}"

log = logging.getLogger("kagami.retarget")
_NO_INT = np.zeros(0, dtype=np.int64)
_NO_FLOAT = np.zeros(0)


class NativeCCLIK(CCLIK):
    """CCLIK with the step compiled (see module doc). Not thread-safe: one caller at a time."""

    backend = "native"

    def __init__(self, robot: RobotModel, gains: Gains | None = None) -> None:
        if _cclik is None:
            raise RuntimeError(f"the compiled CCLIK step (kagami-retarget-native) is not available: {NATIVE_ERROR}")
        super().__init__(robot, gains)
        g, coll, col = self.gains, self.profile.collision, self.collision
        self._task_index = {t.name: i for i, t in enumerate(self.tasks)}
        u8 = np.uint8
        self._native = _cclik.Step(
            robot.model.saveToString(), robot.collision_model.saveToString(),
            ik=self.ik.astype(np.int64), lo_ik=self.lo_ik, hi_ik=self.hi_ik,
            lo_clamp=np.ascontiguousarray(self.lo_clamp), hi_clamp=np.ascontiguousarray(self.hi_clamp),
            vmax_ik=self.vmax_ik.astype(float),
            task_frame=np.array([t.frame_id for t in self.tasks], dtype=np.int64),
            task_position=np.array([t.position for t in self.tasks], dtype=u8),
            task_orientation=np.array([t.orientation for t in self.tasks], dtype=u8),
            task_weight=np.array([t.weight for t in self.tasks], dtype=float),
            chain=np.array([self.chain[t.name] for t in self.tasks], dtype=u8).reshape(len(self.tasks), len(self.ik)),
            support_cols=np.ascontiguousarray(col.support_cols, dtype=u8), joint_of=col.joint_of.astype(np.int64),
            motion=np.ascontiguousarray(col.motion, dtype=float).reshape(col.n_pairs, self.model.nv),
            damping=g.damping, kp=g.kp, kp_orientation=g.kp_orientation, rho=g.rho, alpha=g.alpha, beta=g.beta,
            selection_hold_weight=g.selection_hold_weight, collision_enabled=coll.enabled,
            activation_distance=coll.activation_distance, safety_margin=coll.safety_margin)
        self._native.reset(np.ascontiguousarray(self.q))

    def reset(self, q: np.ndarray | None = None) -> None:
        super().reset(q)
        if hasattr(self, "_native"):  # (CCLIK.__init__ resets before the native step exists)
            self._native.reset(np.ascontiguousarray(self.q))

    def copy_state(self, other: CCLIK) -> None:
        """Take over ``other``'s whole solver state (a CCLIK of the same robot): both then compute
        the same next step. For comparing the two steps."""
        ex = other.exact_at_q
        f = np.ascontiguousarray
        self._native.set_state(f(other.q), f(other.qd), f(other.prev_grad_h), f(other.prev_grad_f),
                               other.prev_near.astype(np.int64), f(other.lower_bound), ex.pairs.astype(np.int64),
                               f(ex.distance), f(ex.p_a).reshape(-1, 3), f(ex.p_b).reshape(-1, 3),
                               f(ex.normal).reshape(-1, 3), bool(other.covered))
        self.q, self.qd = other.q.copy(), other.qd.copy()
        self.selected, self.latched = other.selected, {k: v.copy() for k, v in other.latched.items()}

    def step(self, targets: Mapping[str, Target], dt: float, *, nudges: Mapping[str, np.ndarray] | None = None,
             selected: str | None = None, head: Mapping[str, float] | None = None) -> StepResult:
        """As :meth:`CCLIK.step`, computed by the compiled step."""
        t_start = time.perf_counter()
        self.counters.steps += 1
        nudges = nudges or {}
        selected, tasks = self._active_tasks(targets, selected, self.positions)
        k = len(tasks)
        p_d, v_d, has_v = np.empty((k, 3)), np.zeros((k, 3)), np.ones(k, dtype=np.uint8)
        for i, t in enumerate(tasks):
            p_d[i], v = self._desired(t.name, targets, nudges, selected)
            if v is None:
                has_v[i] = 0
            else:
                v_d[i] = v
        if head:
            head_idx = np.array([self.robot.idx_q(n) for n in head], dtype=np.int64)
            head_val = np.array(list(head.values()), dtype=float)
        else:
            head_idx, head_val = _NO_INT, _NO_FLOAT
        (q, qd, qdd, w, pairs, dist, p_a, p_b, normal, err, clamped, velocity_scaled, guard_acted, held,
         min_after) = self._native.step(np.array([self._task_index[t.name] for t in tasks], dtype=np.int64),
                                        p_d, v_d, has_v, -1 if selected is None else self._task_index[selected],
                                        head_idx, head_val, float(dt))
        c = self.counters
        c.limit_clamps += clamped
        c.velocity_scaled += velocity_scaled
        c.collision_guard_acts += guard_acted
        c.nonfinite_holds += held
        self.q, self.qd = q, qd
        errors = {t.name: float(e) for t, e in zip(tasks, err.tolist()) if t.position}
        return StepResult(q=q.copy(), qd=qd, qdd=qdd, weights=w, near=NearPairs(pairs, dist, p_a, p_b, normal),
                          pair_names=self.collision.names, clamped=clamped, velocity_scaled=velocity_scaled,
                          guard_acted=guard_acted, held=held, errors=errors, min_distance_after=min_after,
                          elapsed_s=time.perf_counter() - t_start)


def make_solver(robot: RobotModel, backend: Backend | str = "auto", gains: Gains | None = None) -> CCLIK:
    """A CCLIK solver for ``robot`` with the chosen step backend (see module doc)."""
    if backend not in BACKENDS:
        raise ValueError(f"unknown CCLIK backend {backend!r}: expected one of {', '.join(BACKENDS)}")
    if backend == "python":
        return CCLIK(robot, gains)
    if backend == "auto" and _cclik is None:
        log.warning("compiled CCLIK step not available (%s): using the Python step, about 2.5x slower", NATIVE_ERROR)
        return CCLIK(robot, gains)
    return NativeCCLIK(robot, gains)
