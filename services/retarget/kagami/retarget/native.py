"""The compiled CCLIK step (``kagami-retarget-native``, C++ on the same Pinocchio and coal libraries).

:class:`NativeCCLIK` is a :class:`~kagami.retarget.cclik.CCLIK` whose :meth:`step` runs in C++
(``services/retarget/native/src/cclik.cpp``): the same equations (Eqs. 1-18), the same safety guard,
in the same order, on the same model and convex geometry, about 2.5 times faster. Everything else
(setup, speech selection and latching, positions, counters) is the Python class's own: the C++ gets
the constant problem (index sets, limits, masks, gains) and the Python CCLIK's constants once, as a
named ``Setup`` (:func:`native_setup`), and returns each step as a named ``Outcome``. The Python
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

from . import cclik
from . import weights as wt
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
        self._task_index = {t.name: i for i, t in enumerate(self.tasks)}
        self._native = _cclik.Step(robot.model.saveToString(), robot.collision_model.saveToString(),
                                   native_setup(self))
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
        exact = _cclik.Near(ex.pairs.astype(np.int64), f(ex.distance), f(ex.p_a).reshape(-1, 3),
                            f(ex.p_b).reshape(-1, 3), f(ex.normal).reshape(-1, 3))
        self._native.set_state(f(other.q), f(other.qd), f(other.prev_grad_h), f(other.prev_grad_f),
                               other.prev_near.astype(np.int64), f(other.lower_bound), exact, bool(other.covered))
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
        o = self._native.step(np.array([self._task_index[t.name] for t in tasks], dtype=np.int64), p_d, v_d, has_v,
                              -1 if selected is None else self._task_index[selected], head_idx, head_val, float(dt))
        c = self.counters
        c.limit_clamps += o.clamped
        c.velocity_scaled += o.velocity_scaled
        c.collision_guard_acts += o.guard_acted
        c.nonfinite_holds += o.held
        q, qd, near = o.q, o.qd, o.near
        self.q, self.qd = q, qd
        errors = {t.name: float(e) for t, e in zip(tasks, o.errors.tolist()) if t.position}
        return StepResult(q=q.copy(), qd=qd, qdd=o.qdd, weights=o.weights,
                          near=NearPairs(near.pairs, near.distance, near.p_a, near.p_b, near.normal),
                          pair_names=self.collision.names, clamped=o.clamped, velocity_scaled=o.velocity_scaled,
                          guard_acted=o.guard_acted, held=o.held, errors=errors,
                          min_distance_after=o.min_distance_after, elapsed_s=time.perf_counter() - t_start)


def native_setup(solver: CCLIK) -> _cclik.Setup:
    """The compiled step's constant problem: ``solver``'s index sets, limits, masks and motion bound,
    its gains and collision settings, and the CCLIK constants of :mod:`.weights` and :mod:`.cclik`."""
    g, coll, col, tasks = solver.gains, solver.profile.collision, solver.collision, solver.tasks
    u8 = np.uint8
    s = _cclik.Setup()
    s.ik = solver.ik.tolist()
    s.lo_ik, s.hi_ik = solver.lo_ik, solver.hi_ik
    s.lo_clamp, s.hi_clamp = solver.lo_clamp, solver.hi_clamp
    s.vmax_ik = solver.vmax_ik.astype(float)
    s.task_frame = [t.frame_id for t in tasks]
    s.task_position = [int(t.position) for t in tasks]
    s.task_orientation = [int(t.orientation) for t in tasks]
    s.task_weight = [float(t.weight) for t in tasks]
    s.chain = np.array([solver.chain[t.name] for t in tasks], dtype=u8).reshape(len(tasks), len(solver.ik))
    s.support_cols = np.asarray(col.support_cols, dtype=u8)
    s.joint_of = col.joint_of.tolist()
    s.motion = np.asarray(col.motion, dtype=float).reshape(col.n_pairs, solver.model.nv)
    s.damping, s.kp, s.kp_orientation = g.damping, g.kp, g.kp_orientation
    s.rho, s.alpha, s.beta, s.selection_hold_weight = g.rho, g.alpha, g.beta, g.selection_hold_weight
    s.collision_enabled = coll.enabled
    s.activation_distance, s.safety_margin = coll.activation_distance, coll.safety_margin
    s.min_distance, s.switch_tie = wt.MIN_DISTANCE, wt.SWITCH_TIE
    s.guard_tolerance, s.guard_overshoot = cclik.GUARD_TOLERANCE, cclik.GUARD_OVERSHOOT
    s.band_tolerance, s.min_gradient_norm2 = cclik.BAND_TOLERANCE, cclik.MIN_GRADIENT_NORM2
    s.guard_slides, s.guard_shrink = cclik.GUARD_SLIDES, list(cclik.GUARD_SHRINK)
    s.iterations, s.iteration_tolerance = cclik.ITERATIONS, cclik.ITERATION_TOLERANCE
    return s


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
