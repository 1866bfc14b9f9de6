"""Kagami's CCLIK step against mink on identical targets, scored by one scorer.

Both solvers get the same Talos upper body (Kagami: the reduced Pinocchio model with its coal hulls;
mink: the simulator's MuJoCo model of the same profile, the same URDF, joints and self-collision
pairs), the same hand and elbow targets (the shared mocap clips resampled to ``--rate`` Hz, scaled by
Kagami's retargeter: both chase exactly these robot-frame points, elbows at the profile's task
weight), the same joint velocity limits (the profile's) and safety margin / activation distance, one
step per target frame. The two alternate frame by frame in this process (which goes first alternates
too). mink runs ``solve_ik`` with a ConfigurationLimit, a VelocityLimit and a CollisionAvoidanceLimit
over the profile's self-collision pairs, solver daqp (a dev/bench-only dependency).

One scorer for both (Pinocchio forward kinematics of each solver's posture after the step):
hand and elbow error |p(q_k) - p_r(t_k)| (mm) against the target of the same frame, joint-limit
violations (joints outside the URDF limits), velocity-limit violations (steps where any IK joint's
|Δq|/Δt exceeds the profile's limit), minimum self-distance over Kagami's coal pairs (every
``--distance-every``-th frame, and every frame where Kagami's guard acted) and penetrating steps
(self-distance < 0 on a checked frame). Step times: wall clock of each solver's call (targets set,
solve, integrate).

    .venv/bin/python bench/retarget_vs_mink.py [--stride 2] [--full] [--distance-every 4]

Last line: ``BENCH retarget-vs-mink step_ratio=... hand_err_ratio_p50=... hand_err_ratio_p95=...
kagami_hand_mm_p50=... mink_hand_mm_p50=... kagami_pen_steps=... mink_pen_steps=...
kagami_violations=... kagami_vel_violations=...`` (ratios Kagami / mink, medians over clips).
"""

from __future__ import annotations

import argparse
import sys
import time
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from kagami.clip.track import ELBOWS, HANDS, task_frames
from kagami.retarget.collision import all_distances
from kagami.retarget.retargeter import Retargeter
from kagami.robot import build_model, load_profile
from kagami.robot.scaling import human_lengths

REPO = Path(__file__).resolve().parents[1]
MOCAP = REPO.parent / "shared" / "data" / "mocap"
FPS_OVERRIDE = {"cmu": 60.0}  # the CMU header says 120 fps; the motion looks natural at ~60 (data README)
VEL_TOL = 1e-9
"""Relative tolerance of the velocity-limit check (rounding of (q + v Δt - q) / Δt)."""


@dataclass
class Score:
    """One solver's per-frame results on one clip."""

    hand: list[float] = field(default_factory=list)
    elbow: list[float] = field(default_factory=list)
    step_s: list[float] = field(default_factory=list)
    limit_violations: int = 0
    vel_violations: int = 0
    vel_worst: float = 0.0
    """Largest |q̇| / limit seen."""
    min_distance: float = np.inf
    pen_steps: int = 0

    def pct(self, what: str, p: float) -> float:
        v = np.asarray(getattr(self, what)) * 1e3
        return float(np.percentile(v, p)) if len(v) else float("nan")


class Scorer:
    """The one scorer: errors, limits, velocities, self-distances of a posture over the IK joints."""

    def __init__(self, robot, rt: Retargeter) -> None:
        self.robot, self.solver = robot, rt.solver
        self.ik = robot.indices(robot.profile.ik_joints)
        self.vmax = rt.solver.vmax_ik
        self.desc = [d.name for d in robot.profile.descriptors]

    def score(self, s: Score, q_before: np.ndarray, q: np.ndarray, targets, dt: float, check_distance: bool) -> None:
        pos = self.solver.positions(q)
        for name, tgt in targets.items():
            err = float(np.linalg.norm(pos[name] - tgt.position))
            (s.hand if name in HANDS else s.elbow if name in ELBOWS else []).append(err)
        s.limit_violations += int(np.count_nonzero((q < self.robot.lower - 1e-12) | (q > self.robot.upper + 1e-12)))
        ratio = float(np.max(np.abs(q[self.ik] - q_before[self.ik]) / dt / self.vmax))
        s.vel_worst = max(s.vel_worst, ratio)
        s.vel_violations += ratio > 1.0 + VEL_TOL
        if check_distance:
            d = float(all_distances(self.robot, q).min())
            s.min_distance = min(s.min_distance, d)
            s.pen_steps += d < 0.0


class MinkSolver:
    """mink on the MuJoCo model of the same profile: position FrameTasks on the descriptor links
    (cost = the profile's task weight), configuration, velocity and collision-avoidance limits."""

    def __init__(self, robot, rate: float) -> None:
        import mink
        import mujoco

        from kagami.sim.model import build_model as build_sim

        self.mink, self.mujoco = mink, mujoco
        prof = robot.profile
        sim = build_sim(prof)
        self.model = sim.model
        self.configuration = mink.Configuration(self.model)
        self.names = prof.ik_joints
        self.qadr = np.array([self.model.jnt_qposadr[self.model.joint(n).id] for n in self.names])
        self.pin_idx = robot.indices(self.names)
        self.tasks = {d.name: mink.FrameTask(frame_name=d.frame, frame_type="body", position_cost=float(d.weight),
                                             orientation_cost=0.0) for d in prof.descriptors}
        geoms: dict[str, list[int]] = {}
        for g in range(self.model.ngeom):
            body = mujoco.mj_id2name(self.model, mujoco.mjtObj.mjOBJ_BODY, int(self.model.geom_bodyid[g]))
            geoms.setdefault(body, []).append(g)
        pairs = [(geoms[a], geoms[b]) for a, b in sim.self_pairs if a in geoms and b in geoms]
        self.limits = [
            mink.ConfigurationLimit(self.model),
            mink.VelocityLimit(self.model, {n: prof.velocity_limits[n] for n in self.names}),
            mink.CollisionAvoidanceLimit(self.model, geom_pairs=pairs,
                                         minimum_distance_from_collisions=prof.collision.safety_margin,
                                         collision_detection_distance=prof.collision.activation_distance),
        ]
        self.n_pairs = len(pairs)
        self.q0 = sim.initial_data().qpos.copy()
        self.frozen = np.setdiff1d(np.arange(self.model.nq), self.qadr)

    def reset(self, q_pin: np.ndarray) -> None:
        q = self.q0.copy()
        q[self.qadr] = q_pin[self.pin_idx]
        self.configuration.update(q)

    def step(self, targets, dt: float) -> None:
        mink = self.mink
        active = []
        for name, tgt in targets.items():
            task = self.tasks[name]
            task.set_target(mink.SE3.from_translation(tgt.position))
            active.append(task)
        vel = mink.solve_ik(self.configuration, active, dt, solver="daqp", damping=1e-3, limits=self.limits)
        self.configuration.integrate_inplace(vel, dt)
        q = self.configuration.q
        if np.any(q[self.frozen] != self.q0[self.frozen]):  # only the IK joints move (as in Kagami)
            q = q.copy()
            q[self.frozen] = self.q0[self.frozen]
            self.configuration.update(q)

    def q_pin(self, base: np.ndarray) -> np.ndarray:
        q = base.copy()
        q[self.pin_idx] = self.configuration.q[self.qadr]
        return q


def run_clip(robot, names, points, rate: float, stride: int, distance_every: int, backend: str,
             settle_s: float = 2.0):
    """Both solvers on one clip (frames ``::stride`` of the resampled track after the settle phase)."""
    lengths = human_lengths(robot.profile, [dict(zip(names, p)) for p in points])
    rt = Retargeter(robot, human_lengths=lengths, backend=backend)
    kagami = rt.solver
    mk = MinkSolver(robot, rate)
    scorer = Scorer(robot, rt)
    dt = 1.0 / rate
    n_settle = int(round(settle_s * rate))
    settle = task_frames(names, np.repeat(points[:1], n_settle, axis=0), rate)
    first = rt.targets(settle[0])
    for _ in range(n_settle):  # both start on the clip's first pose
        kagami.step(first, dt)
        mk.step(first, dt)
    frames = task_frames(names, points, rate, start=n_settle)
    ks, ms = Score(), Score()
    guard_before = kagami.counters.collision_guard_acts
    for k, frame in enumerate(frames):
        targets = rt.targets(frame)
        scored = k % stride == 0
        order = (0, 1) if k % 2 == 0 else (1, 0)
        for who in order:
            if who == 0:
                q_before = kagami.q.copy()
                t0 = time.perf_counter()
                kagami.step(targets, dt)
                elapsed = time.perf_counter() - t0
                acted = kagami.counters.collision_guard_acts != guard_before
                guard_before = kagami.counters.collision_guard_acts
                ks.step_s.append(elapsed)
                scorer.score(ks, q_before, kagami.q, targets, dt,
                             check_distance=scored and (k % distance_every == 0 or acted))
            else:
                q_before = mk.q_pin(kagami.robot.q_reference)
                t0 = time.perf_counter()
                mk.step(targets, dt)
                elapsed = time.perf_counter() - t0
                ms.step_s.append(elapsed)
                scorer.score(ms, q_before, mk.q_pin(kagami.robot.q_reference), targets, dt,
                             check_distance=scored and k % distance_every == 0)
        if not scored:  # errors are kept on scored frames only (the step still runs on every frame)
            for s in (ks, ms):
                del s.hand[-2:], s.elbow[-2:]
    return ks, ms, mk.n_pairs


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--robot", default="talos")
    ap.add_argument("--rate", type=float, default=200.0)
    ap.add_argument("--seconds", type=float, default=4.0,
                    help="at most this much of each clip (from its start) [4]; --full: all of it")
    ap.add_argument("--stride", type=int, default=1, help="score every n-th frame (every frame is stepped) [1]")
    ap.add_argument("--distance-every", type=int, default=5,
                    help="all-pair self-distance of both postures every n-th scored frame, and of Kagami's on "
                         "every frame its guard acted [5]")
    ap.add_argument("--backend", choices=("native", "python"), default="native",
                    help="Kagami's CCLIK step: the compiled one (what runs) or the Python reference [native]")
    ap.add_argument("--full", action="store_true", help="whole clips, every frame scored, distances every frame")
    args = ap.parse_args(argv)
    if args.full:
        args.seconds, args.stride, args.distance_every = float("inf"), 1, 1
    t_start = time.perf_counter()
    try:
        import mink  # noqa: F401
    except ImportError:
        print("mink is not installed (a dev dependency: .tools/bin/uv sync --frozen): skipped")
        return 0
    clips = sorted(MOCAP.glob("**/*.bvh")) if MOCAP.is_dir() else []
    if not clips:
        print(f"no mocap clips under {MOCAP}: skipped")
        return 0
    from kagami.perception.bvh import descriptor_track, load_bvh

    robot = build_model(load_profile(args.robot))
    rows = []
    for path in clips:
        track = descriptor_track(load_bvh(path, fps=FPS_OVERRIDE.get(path.parent.name)), args.rate, anchor="follow")
        n = int(min(len(track.points), args.seconds * args.rate))
        ks, ms, n_pairs = run_clip(robot, track.names, track.points[:n], args.rate, args.stride,
                                   args.distance_every, args.backend)
        rows.append((path.stem, n, ks, ms))
    print(f"robot {args.robot}: {len(robot.profile.ik_joints)} IK joints, Kagami {len(robot.pairs)} coal pairs, "
          f"mink {n_pairs} MuJoCo pairs, {args.rate:g} Hz")
    head = (f"{'clip':40s} {'solver':6s} {'steps':>5s} {'hand p50':>8s} {'hand p95':>8s} {'elb p50':>7s} "
            f"{'elb p95':>7s} {'lim':>3s} {'vel':>3s} {'qd/max':>6s} {'min d mm':>8s} {'pen':>3s} {'step ms':>7s}")
    print(head)
    print("-" * len(head))
    for name, n, ks, ms in rows:
        for label, s in (("kagami", ks), ("mink", ms)):
            print(f"{name[:40]:40s} {label:6s} {n:5d} {s.pct('hand', 50):8.2f} {s.pct('hand', 95):8.2f} "
                  f"{s.pct('elbow', 50):7.2f} {s.pct('elbow', 95):7.2f} {s.limit_violations:3d} {s.vel_violations:3d} "
                  f"{s.vel_worst:6.2f} {s.min_distance * 1e3:8.2f} {s.pen_steps:3d} {np.median(s.step_s) * 1e3:7.3f}")
    step_ratio = np.median([np.median(k.step_s) / np.median(m.step_s) for _, _, k, m in rows])
    p50 = np.median([k.pct("hand", 50) / m.pct("hand", 50) for _, _, k, m in rows])
    p95 = np.median([k.pct("hand", 95) / m.pct("hand", 95) for _, _, k, m in rows])
    k_all = np.concatenate([k.hand for _, _, k, _ in rows]) * 1e3
    m_all = np.concatenate([m.hand for _, _, _, m in rows]) * 1e3
    print(f"total {time.perf_counter() - t_start:.1f} s")
    print(f"BENCH retarget-vs-mink step_ratio={step_ratio:.3f} hand_err_ratio_p50={p50:.3f} hand_err_ratio_p95={p95:.3f} "
          f"kagami_hand_mm_p50={np.median(k_all):.2f} mink_hand_mm_p50={np.median(m_all):.2f} "
          f"kagami_pen_steps={sum(k.pen_steps for _, _, k, _ in rows)} "
          f"mink_pen_steps={sum(m.pen_steps for _, _, _, m in rows)} "
          f"kagami_violations={sum(k.limit_violations for _, _, k, _ in rows)} "
          f"kagami_vel_violations={sum(k.vel_violations for _, _, k, _ in rows)}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
