"""Constrained closed-loop inverse kinematics, one step per task frame (paper Sections IV-V).

    q̇_c = J* (v_d + K_p e),   J* = W⁻¹ Jᵀ (J W⁻¹ Jᵀ + λ² I)⁻¹                  (Eqs. 5-6)
    W   = a W_JL + (1 - a) W_COL,   a = 1 / (N_c + 1)                          (Eqs. 17-18)

W_JL follows Eqs. 7-8 with the previous step's gradient; W_COL averages Eq. 11 over the N_c pairs
the broad phase found within the activation distance (Eqs. 9-16); pairs farther away have
∇f ≈ 0, i.e. W_COL_j = I, and are not "checked". Speech (Section V): nudges give
p_d = p_r + Δp; when a descriptor is selected, the selection matrix s gives zero priority to the
other descriptors' references: descriptors upstream on the selected one's chain (its elbow) leave
the task, every other descriptor holds the position it had when the selection began, and the
weights of joints outside the selected chain are multiplied by ``selection_hold_weight`` (s
premultiplying W).

Safety beyond the paper, in this order, each counted when it acts:
1. NaN/Inf guard: a non-finite q̇ (or head value) holds the last good posture.
2. Velocity and joint limits: each IK joint has a velocity box, its velocity limit intersected with
   what keeps it ``position_margin`` inside its limits over the step; a q̇ outside it is saturated in
   the null space (:mod:`saturation`, Flacco et al.: the worst joint is fixed at its bound and Eq. 6
   re-solved for the others) instead of being scaled down uniformly (every joint slowed).
3. Joint limits: the integrated posture is clamped ``position_margin`` inside the limits (a backstop:
   the box already keeps it there, but for rounding).
4. Collision guard: the step (IK and head joints) is checked exactly with coal; if any pair would
   end below the safety margin (or closer than it already is, when it starts inside it), the part of
   the step approaching that pair is removed along its distance gradient (the arm slides along the
   constraint instead of stopping), then the step is shrunk, down to zero (hold) if needed. The slide
   moves inside the IK joints' velocity boxes (a joint at its velocity bound counts as at a limit), so
   the guard never makes a joint faster than its limit (issue 17: it did, by up to 1.56x).
   A pair is skipped only when its distance lower bound (the last exact distance minus
   Σ|Δq_i|·R_i(g) over the joints moving one of its geometries, see :mod:`collision`) proves it
   stays beyond the activation distance; the exact distances computed here at the new posture are
   reused by the next step.
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field
from functools import cached_property

import numpy as np
import pinocchio as pin

from kagami.robot import Gains
from kagami.robot.model import RobotModel

from . import jacobian as jac
from . import weights as wt
from .collision import EMPTY, NearPairs, PairDistance, SelfCollision
from .saturation import saturate_in_null_space

# x = a⁻¹ b for the symmetric positive definite J W⁻¹ Jᵀ + λ² I of Eq. 6 (never singular: λ > 0): numpy's
# LAPACK gufunc directly (``np.linalg.solve`` wraps it in ~4 µs of checks and an ``errstate`` per call, a
# tenth of a CCLIK step); numpy's public solve if a numpy release moves the gufunc
try:
    from numpy.linalg._umath_linalg import solve1 as _solve
except ImportError:  # pragma: no cover - other numpy layouts
    _solve = np.linalg.solve

GUARD_TOLERANCE = 1e-9
"""m: a pair ending less than this below its floor does not violate it (rounding of the exact distance)."""
GUARD_OVERSHOOT = 2e-4
"""m: a slide aims this far beyond a violated floor (the distance gradient is a linearization)."""
GUARD_SLIDES = 3
"""Slides tried (each followed by an exact check) before the step is shrunk."""
GUARD_SHRINK = (0.5, 0.2, 0.05)
"""Scales of the (slid) step tried in turn before holding."""
BAND_TOLERANCE = 1e-12
"""rad: a joint this close to its limits band counts as at the limit (it cannot help a slide)."""
MIN_GRADIENT_NORM2 = 1e-12
"""A violating pair's distance gradient with a squared norm below this gives no slide direction."""


@dataclass(frozen=True, eq=False)
class Target:
    """A descriptor's reference p_r, ṗ_r in the robot base frame (after scaling)."""

    position: np.ndarray
    velocity: np.ndarray


@dataclass(frozen=True, eq=False)
class StepResult:
    """Outcome of one CCLIK step. Vectors over the reduced model's q unless noted."""

    q: np.ndarray
    qd: np.ndarray
    qdd: np.ndarray
    weights: np.ndarray
    """Diagonal of W over the IK joints."""
    near: NearPairs
    """The N_c pairs within the activation distance at the start of the step (Eq. 16)."""
    pair_names: Sequence[tuple[str, str]]
    """Link names of every pair of the model (indexed like ``near.pairs``)."""
    clamped: int
    velocity_scaled: bool
    guard_acted: bool
    held: bool
    errors: dict[str, float] = field(default_factory=dict)
    """Position error |p_d - p| (m) per tracked descriptor, before the step."""
    min_distance_after: float | None = None
    """Exact minimum self-distance at the new posture among the pairs the guard checked (all pairs
    that could be under the activation distance); None when none could (all farther)."""
    elapsed_s: float = 0.0
    """Wall-clock time the step took (s)."""

    @property
    def n_checked_pairs(self) -> int:
        return len(self.near)

    @cached_property
    def nearest(self) -> PairDistance | None:
        """The nearest of the N_c pairs (computed on demand: the service reads it at a low rate)."""
        return self.near.nearest()

    @cached_property
    def nearest_names(self) -> tuple[str, str] | None:
        return self.pair_names[self.nearest.pair] if self.nearest is not None else None


@dataclass
class Counters:
    steps: int = 0
    limit_clamps: int = 0
    velocity_scaled: int = 0
    collision_guard_acts: int = 0
    nonfinite_holds: int = 0


class CCLIK:
    """CCLIK solver state for one robot (not thread-safe: one caller at a time)."""

    backend = "python"

    def __init__(self, robot: RobotModel, gains: Gains | None = None) -> None:
        self.robot = robot
        self.profile = robot.profile
        self.gains = gains or self.profile.gains
        self.model = robot.model
        self.data = self.model.createData()
        self.check_data = self.model.createData()
        self.pos_data = self.model.createData()
        self.ik = robot.indices(self.profile.ik_joints)
        self.head = robot.indices(self.profile.head_joints.joints)
        margin = self.profile.position_margin
        self.lo_ik, self.hi_ik = robot.lower[self.ik], robot.upper[self.ik]
        self.lo_clamp = robot.lower + margin
        self.hi_clamp = robot.upper - margin
        self.vmax_ik = np.array([self.profile.velocity_limits[j] for j in self.profile.ik_joints])
        self.collision = SelfCollision(robot, self.ik)
        self.tasks = [jac.TaskRows(d.name, robot.frame_id(d.frame), d.position, d.orientation, d.weight)
                      for d in self.profile.descriptors]
        self.chain = {t.name: self._chain_mask(t.frame_id) for t in self.tasks}
        self.upstream = {a: {b: bool(np.all(self.chain[a] >= self.chain[b])) for b in self.chain} for a in self.chain}
        """upstream[a][b]: every joint moving b also moves a (b sits on a's chain, e.g. elbow of a hand)."""
        self.counters = Counters()
        self._row_w_cache: dict[tuple[str, ...], np.ndarray | None] = {}
        self.reset()

    # ------------------------------------------------------------ setup helpers
    def _chain_mask(self, frame_id: int) -> np.ndarray:
        """IK columns that move ``frame_id`` (its parent joint's support)."""
        joint = self.model.frames[frame_id].parentJoint
        support = self.collision.support[joint]
        return support[self.ik]

    def reset(self, q: np.ndarray | None = None) -> None:
        """Start (again) from q (default: the profile's reference posture)."""
        q = np.array(self.robot.q_reference if q is None else q, dtype=float)
        self.q = np.clip(q, self.lo_clamp, self.hi_clamp)
        self.qd = np.zeros(self.model.nv)
        self.prev_grad_h = wt.joint_limit_gradient(self.q[self.ik], self.lo_ik, self.hi_ik)
        self.prev_grad_f = np.zeros((self.collision.n_pairs, len(self.ik)))
        """∇f of each pair at the previous step (Eq. 11's switch), zero where the pair was not near."""
        self.prev_near = np.zeros(0, dtype=int)
        self.lower_bound = np.full(self.collision.n_pairs, -np.inf)
        self.exact_at_q: NearPairs = EMPTY
        self.covered = False
        """The guard's last check was committed at self.q: every pair not in exact_at_q has a
        lower bound at or beyond the activation distance, so _near needs no distance."""
        self.selected: str | None = None
        self.latched: dict[str, np.ndarray] = {}
        jac.forward(self.model, self.data, self.q)
        self.reference_rotation = {t.name: jac.frame_rotation(self.data, t.frame_id) for t in self.tasks}

    def positions(self, q: np.ndarray | None = None) -> dict[str, np.ndarray]:
        """Robot descriptor positions at q (default: current)."""
        data = self.pos_data
        pin.framesForwardKinematics(self.model, data, self.q if q is None else q)
        return {t.name: data.oMf[t.frame_id].translation.copy() for t in self.tasks}

    # ------------------------------------------------------------ weights
    def _collision_weights(self, near: NearPairs) -> tuple[np.ndarray, np.ndarray]:
        """Per-pair W_COL_j diagonals (Eqs. 9-15, switch of Eq. 11), k x n; and the ∂d/∂q rows."""
        g = self.gains
        dd = self.collision.gradients(self.data, near)
        grad_f = wt.collision_potential_derivative(near.distance, g.rho, g.alpha, g.beta)[:, None] * dd
        prev = self.prev_grad_f[near.pairs]  # zero for pairs that were not near at the previous step
        self.prev_grad_f[self.prev_near] = 0.0
        self.prev_grad_f[near.pairs] = grad_f
        self.prev_near = near.pairs
        return wt.switched_weights(grad_f, prev), dd

    # ------------------------------------------------------------ task rows
    def _desired(self, name: str, targets: Mapping[str, Target], nudges: Mapping[str, np.ndarray],
                 selected: str | None) -> tuple[np.ndarray, np.ndarray | None]:
        """p_d and v_d of a position task (Eq. 5, Section V): p_r + Δp at ṗ_r, or, while another
        descriptor is selected, the latched position with no feed-forward velocity (None)."""
        if selected is not None and name != selected:
            return self.latched[name], None
        tgt = targets[name]
        nudge = nudges.get(name)
        return (tgt.position if nudge is None else tgt.position + nudge), tgt.velocity

    def _task_velocity(self, tasks: list[jac.TaskRows], targets: Mapping[str, Target],
                       nudges: Mapping[str, np.ndarray], selected: str | None,
                       dt: float) -> tuple[np.ndarray, dict[str, float]]:
        """Right-hand side v_d + K_p e of Eq. 5 stacked like J (Eqs. 1-4), and |p_d - p| per position task.

        The step's output is the posture at the frame's target time, so the posture it starts from is
        the one of the previous target time: Eq. 5 is evaluated there, e = p_d - v_d Δt - p (the target
        moved by v_d Δt since), and the feed-forward v_d carries the posture onto p_d instead of one
        step past it (with e = p_d - p, K_p e and v_d Δt would both cover the same motion). K_p is
        capped at 1/Δt: a step never corrects more than the whole error (K_p Δt > 1 overshoots, and
        diverges past 2, when frames come late and Δt grows)."""
        g, data = self.gains, self.data
        kp = min(g.kp, 1.0 / dt)
        b = np.empty(sum(t.size for t in tasks))
        errors: dict[str, float] = {}
        row = 0
        for t in tasks:
            if t.orientation:
                e_w = jac.orientation_error(self.reference_rotation[t.name], data.oMf[t.frame_id].rotation)
                b[row:row + 3] = g.kp_orientation * e_w
                row += 3
            if t.position:
                p_d, v_d = self._desired(t.name, targets, nudges, selected)
                e = p_d - data.oMf[t.frame_id].translation
                errors[t.name] = math.sqrt(e @ e)
                b[row:row + 3] = kp * e if v_d is None else v_d + kp * (e - dt * v_d)
                row += 3
        return b, errors

    def _row_weights(self, tasks: list[jac.TaskRows]) -> np.ndarray | None:
        """Per-row task weights of the stacked task (None when all are 1), cached per task set."""
        key = tuple(t.name for t in tasks)
        if key not in self._row_w_cache:
            w = np.concatenate([np.full(t.size, t.weight) for t in tasks]) if tasks else np.zeros(0)
            self._row_w_cache[key] = w if np.any(w != 1.0) else None
        return self._row_w_cache[key]

    def _active_tasks(self, targets: Mapping[str, Target], selected: str | None,
                      positions: Callable[[], dict[str, np.ndarray]]) -> tuple[str | None, list[jac.TaskRows]]:
        """The speech selection in force and the descriptors in the task (Section V): a selection
        latches the other descriptors where they are (``positions()``: at the current q) and drops
        the descriptors upstream of the selected one (zero priority)."""
        if selected not in targets:
            selected = None
        if selected != self.selected:
            self.latched = positions() if selected is not None else {}
            self.selected = selected
        tasks = [t for t in self.tasks if t.name in targets or (selected is not None and t.name in self.latched)]
        if selected is not None:
            tasks = [t for t in tasks if t.name == selected or not self.upstream[selected][t.name]]
        return selected, tasks

    # ------------------------------------------------------------ the step
    def step(self, targets: Mapping[str, Target], dt: float, *, nudges: Mapping[str, np.ndarray] | None = None,
             selected: str | None = None, head: Mapping[str, float] | None = None) -> StepResult:
        """One CCLIK step toward ``targets`` (descriptor name -> robot-frame target) over ``dt`` s.

        ``nudges``: Δp per descriptor (robot frame). ``selected``: speech-selected descriptor.
        ``head``: desired head joint values (already limited by :mod:`head`), moved in this step.
        """
        t_start = time.perf_counter()
        g, model, data = self.gains, self.model, self.data
        self.counters.steps += 1
        nudges = nudges or {}
        jac.forward(model, data, self.q)
        q_ik = self.q[self.ik]

        selected, tasks = self._active_tasks(
            targets, selected, lambda: {t.name: jac.frame_position(data, t.frame_id) for t in self.tasks})

        # Eqs. 1-5: stacked Jacobian, desired velocity, error.
        J = jac.task_jacobian(model, data, tasks, self.ik)
        b, errors = self._task_velocity(tasks, targets, nudges, selected, dt)
        row_w = self._row_weights(tasks)
        if row_w is not None:  # task weights (profile): scale rows of J and of the right-hand side
            J = J * row_w[:, None]
            b = b * row_w

        # Eqs. 7-8 and 9-18: weights.
        grad_h = wt.joint_limit_gradient(q_ik, self.lo_ik, self.hi_ik)
        w_jl = wt.switched_weights(grad_h, self.prev_grad_h)
        self.prev_grad_h = grad_h
        act = self.profile.collision.activation_distance
        near = self._near(act) if self.profile.collision.enabled else EMPTY
        w_col, dd = self._collision_weights(near)
        w = wt.composite_weights(w_jl, w_col)
        if selected is not None:
            w = np.where(self.chain[selected], w, w * g.selection_hold_weight)

        # Eq. 6: weighted damped pseudo-inverse.
        if len(b):
            winv_jt = (J / w).T
            A = J @ winv_jt
            A.flat[::len(b) + 1] += g.damping**2
            qd_ik = winv_jt @ _solve(A, b)
        else:
            qd_ik = np.zeros(len(self.ik))

        held = not math.isfinite(float(np.add.reduce(qd_ik)))  # any NaN/Inf makes the sum non-finite
        held = held or bool(head) and not all(math.isfinite(v) for v in head.values())
        if held:
            self.counters.nonfinite_holds += 1
            qd_ik = np.zeros(len(self.ik))
        # limits band: position_margin inside the limits, or out to q where q already is outside (never pushed)
        band = (np.minimum(self.lo_clamp, self.q), np.maximum(self.hi_clamp, self.q))
        # each IK joint's velocity box: its velocity limit and what keeps it in the band over dt
        lo_v = np.maximum(-self.vmax_ik, (band[0][self.ik] - q_ik) / dt)
        hi_v = np.minimum(self.vmax_ik, (band[1][self.ik] - q_ik) / dt)
        velocity_scaled = False
        if len(b) and not held:  # saturation in the null space (saturation.py, Flacco et al.)
            qd_ik, n_sat = saturate_in_null_space(J, b, w, g.damping, qd_ik, lo_v, hi_v, self.vmax_ik, _solve)
            velocity_scaled = n_sat > 0
            self.counters.velocity_scaled += velocity_scaled

        q_new = self.q.copy()
        q_new[self.ik] += qd_ik * dt
        if head and not held:
            for name, value in head.items():
                q_new[self.robot.idx_q(name)] = value
        unclamped = q_new.copy()
        q_new = np.minimum(np.maximum(q_new, band[0]), band[1])
        clamped = int(np.count_nonzero(q_new != unclamped))
        self.counters.limit_clamps += clamped

        guard_acted = False
        if self.profile.collision.enabled and self.collision.n_pairs:
            # the guard's box: the band, and for the IK joints their velocity limit over dt (a slide
            # never makes a joint faster than its limit; the slide's "at a limit" includes this bound)
            guard_lo, guard_hi = band[0].copy(), band[1].copy()
            guard_lo[self.ik] = np.maximum(guard_lo[self.ik], q_ik - self.vmax_ik * dt)
            guard_hi[self.ik] = np.minimum(guard_hi[self.ik], q_ik + self.vmax_ik * dt)
            q_new, guard_acted = self._guard(q_new, near, dd, (guard_lo, guard_hi))
            if guard_acted:
                self.counters.collision_guard_acts += 1

        qd = (q_new - self.q) / dt
        qdd = (qd - self.qd) / dt
        self.q, self.qd = q_new, qd
        after = self.exact_at_q
        min_after = float(np.minimum.reduce(after.distance)) if len(after) else None
        return StepResult(q=q_new.copy(), qd=qd, qdd=qdd, weights=w, near=near, pair_names=self.collision.names,
                          clamped=clamped, velocity_scaled=velocity_scaled, guard_acted=guard_acted, held=held,
                          errors=errors, min_distance_after=min_after, elapsed_s=time.perf_counter() - t_start)

    # ------------------------------------------------------------ distances and the final guard
    def _near(self, within: float) -> NearPairs:
        """Pairs closer than ``within`` at the current q (self.data after FK), reusing exact
        distances the guard already computed at this q."""
        known = self.exact_at_q
        if self.covered and within == self.profile.collision.activation_distance:
            return known
        need = self.lower_bound < within
        if len(known):
            need[known.pairs] = False
        fresh = np.flatnonzero(need)
        if not len(fresh):
            return known
        dist, new = self.collision.scan(self.data, fresh, within)
        self.lower_bound[fresh] = dist
        return _concat(known, new)

    def _check(self, q: np.ndarray, floor: np.ndarray) -> tuple[NearPairs, NearPairs, np.ndarray, np.ndarray]:
        """Exact distances at q of every pair the motion bound cannot rule out (details of those within
        the activation distance); the violators of ``floor``; and the pairs' new lower bounds."""
        act = self.profile.collision.activation_distance
        pin.forwardKinematics(self.model, self.check_data, q)
        lb = self.lower_bound - self.collision.motion_bound(q - self.q)
        candidates = np.flatnonzero(lb < act)
        dist, found = self.collision.scan(self.check_data, candidates, act)
        lb[candidates] = dist
        bad = np.flatnonzero(found.distance < floor[found.pairs] - GUARD_TOLERANCE)
        return found, (_take(found, bad) if len(bad) else EMPTY), lb

    def _commit(self, found: NearPairs, lb: np.ndarray) -> None:
        self.lower_bound = lb
        self.exact_at_q = found
        self.covered = True

    def _guard(self, q_new: np.ndarray, near: NearPairs, dd: np.ndarray,
               band: tuple[np.ndarray, np.ndarray]) -> tuple[np.ndarray, bool]:
        margin = self.profile.collision.safety_margin
        floor = np.full(self.collision.n_pairs, margin)  # per pair: min(margin, current distance)
        floor[near.pairs] = np.minimum(margin, near.distance)
        found, bad, lb = self._check(q_new, floor)
        if not len(bad):
            self._commit(found, lb)
            return q_new, False
        # 1. slide: remove from the step what approaches each violating pair, along its distance
        #    gradient (Eq. 10 at the current q) over the joints free to move that way (Newton steps
        #    on the exact distance at the candidate); joints at a limit cannot help
        row = {int(k): i for i, k in enumerate(near.pairs)}
        lo_band, hi_band = band
        candidate = q_new
        for _ in range(GUARD_SLIDES):
            ik_step = candidate[self.ik] - self.q[self.ik]
            at_hi = candidate[self.ik] >= hi_band[self.ik] - BAND_TOLERANCE
            at_lo = candidate[self.ik] <= lo_band[self.ik] + BAND_TOLERANCE
            moved = False
            for k, d in zip(bad.pairs.tolist(), bad.distance.tolist()):
                i = row.get(k)
                if i is None:
                    continue
                gd = dd[i] * ~((dd[i] > 0) & at_hi | (dd[i] < 0) & at_lo)
                norm2 = float(gd @ gd)
                if norm2 > MIN_GRADIENT_NORM2:
                    ik_step = ik_step + gd * (floor[k] + GUARD_OVERSHOOT - d) / norm2
                    moved = True
            if not moved:
                break
            candidate = candidate.copy()
            candidate[self.ik] = self.q[self.ik] + ik_step
            candidate = np.clip(candidate, lo_band, hi_band)
            found, bad, lb = self._check(candidate, floor)
            if not len(bad):
                self._commit(found, lb)
                return candidate, True
        # 2. shrink the (slid) step; zero (hold) always satisfies the guard
        step = candidate - self.q
        for scale in GUARD_SHRINK:
            trial = self.q + scale * step
            found, bad, lb = self._check(trial, floor)
            if not len(bad):
                self._commit(found, lb)
                return trial, True
        self.exact_at_q = EMPTY
        self.covered = False
        return self.q.copy(), True


def _take(near: NearPairs, idx: np.ndarray) -> NearPairs:
    if len(idx) == len(near):
        return near
    return NearPairs(near.pairs[idx], near.distance[idx], near.p_a[idx], near.p_b[idx], near.normal[idx])


def _concat(a: NearPairs, b: NearPairs) -> NearPairs:
    if not len(a):
        return b
    if not len(b):
        return a
    return NearPairs(np.concatenate([a.pairs, b.pairs]), np.concatenate([a.distance, b.distance]),
                     np.vstack([a.p_a, b.p_a]), np.vstack([a.p_b, b.p_b]), np.vstack([a.normal, b.normal]))
