"""Motion lag as the operator feels it: how far the simulated robot's hand trails the human's.

Starts the whole stack (sim as the robot, servo, retarget, sync, perception, console) as real
processes on an isolated Zenoh bus on loopback, perception's body source (the synthetic
demonstrator, or a BVH clip with ``--body bvh:FILE``) running from the start. Once the servo has
been tracking for ``--settle-seconds`` (a reference gone stale while the stack started up is
resumed, as an operator would), the bench records, during the *gesture* window:

* the human's hands: every ``BodyKeypoints`` (noise-free sensor model), placed at the instant the
  person was there — the header stamp minus the sensor model's ``--latency-s`` — and mapped into
  the robot's base frame exactly as retarget scales them (``kagami.robot.scaling``: shoulder
  anchor, limb scale, axes), then resampled densely by a natural cubic spline;
* the robot's hands: forward kinematics (Pinocchio, the profile's reduced model) of every
  ``robot/state`` the sim publishes, at the time the joints were there (``sample_ns``);
* the trace latency: keypoints message → first joint command derived from it (as
  ``bench/latency.py``).

The lag per hand is the shift best aligning the two trajectories, by normalized cross-correlation
over sliding 2 s windows (``kagami.runtime.motionlag``); the residual is the distance left after
the shift; the overshoot is how far the robot's hand passes its resting position where the
human's hand comes to rest.

    .venv/bin/python bench/lag.py [--body-rate-hz 14|30] [--latency-s 0.03] [--seconds 20]
                                  [--sync-args "--predict true"] [--body bvh:../shared/data/mocap/...]
                                  [--save rec.npz | --load rec.npz]

Last line: ``BENCH lag lag_ms_p50=... lag_ms_p95=... residual_mm_p50=... overshoot_mm_p95=...
trace_ms_p99=... stack_cpu_idle=... stack_cpu_gesture=... body_hz=... windows=... stops=... tracked=...
state_hz=...`` (CPU in cores, every service summed; ``tracked``: the share of the gesture window
analysed).
"""

from __future__ import annotations

import argparse
import shlex
import sys
import threading
import time
from pathlib import Path

import numpy as np
import pinocchio as pin

from kagami.protocol import BodyKeypoints, Header, JointCommand, JointState, ServoCommand, ServoStatus, SourceControl
from kagami.robot import load_profile
from kagami.robot.model import build_model
from kagami.robot.scaling import build_maps
from kagami.sync.core import Synchronizer
from kagami.runtime.motionlag import motion_stops, natural_spline, overshoot, resample, window_lags

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "tests"))  # the test support package
from support.harness import CpuMeter, TestBus, free_port, measure_window, running_stack  # noqa: E402

HANDS = ("left_wrist", "right_wrist")
DT = 0.005


class Recorder:
    """Keypoints, joint states and trace stamps received while ``on`` is set."""

    def __init__(self) -> None:
        self.on = threading.Event()
        self.lock = threading.Lock()
        self.keypoints: list[tuple[int, tuple[str, ...], np.ndarray]] = []
        self.states: list[tuple[int, tuple[str, ...], np.ndarray]] = []
        self.kp_stamp: dict[tuple[str, int], int] = {}
        self.cmd_stamp: dict[tuple[str, int], int] = {}
        self.modes: list[tuple[int, str, str]] = []

    def on_keypoints(self, msg: BodyKeypoints) -> None:
        if self.on.is_set():
            pts = np.asarray(msg.points, float).reshape(len(msg.names), 3)
            with self.lock:
                self.keypoints.append((msg.header.stamp_ns, tuple(msg.names), pts))
                self.kp_stamp[(msg.header.source, msg.header.seq)] = msg.header.stamp_ns

    def on_state(self, msg: JointState) -> None:
        if self.on.is_set():
            t = msg.sample_ns if msg.sample_ns is not None else msg.header.stamp_ns
            with self.lock:
                self.states.append((t, tuple(msg.names), np.asarray(msg.q, float)))

    def on_status(self, msg: ServoStatus) -> None:
        if self.on.is_set():
            with self.lock:
                self.modes.append((msg.header.stamp_ns, msg.mode, msg.reason))

    def on_command(self, msg: JointCommand) -> None:
        o = msg.header.origin
        if self.on.is_set() and o is not None:
            with self.lock:
                self.cmd_stamp.setdefault((o.source, o.seq), msg.header.stamp_ns)


class Kinematics:
    """The profile's reduced model: the hands' robot frames, and the human -> robot scaling maps."""

    def __init__(self, profile_name: str) -> None:
        profile = load_profile(profile_name)
        self.robot = build_model(profile)
        model = self.robot.model
        self.data = model.createData()
        pin.framesForwardKinematics(model, self.data, self.robot.q_reference)
        frames = {f.name: self.data.oMf[i].translation.copy() for i, f in enumerate(model.frames)}
        self.maps = build_maps(profile, frames)
        self.frame_ids = {d.name: self.robot.frame_id(d.frame) for d in profile.descriptors if d.name in HANDS}
        self._index: dict[tuple[str, ...], tuple[np.ndarray, np.ndarray]] = {}

    def hands(self, names: tuple[str, ...], q: np.ndarray) -> dict[str, np.ndarray]:
        """Hand frame positions (base frame) for a measured joint state."""
        if names not in self._index:
            known = [(i, self.robot.idx_q(n)) for i, n in enumerate(names) if self.robot.model.existJointName(n)]
            self._index[names] = (np.array([a for a, _ in known], int), np.array([b for _, b in known], int))
        src, dst = self._index[names]
        full = self.robot.q_reference.copy()
        full[dst] = q[src]
        pin.framesForwardKinematics(self.robot.model, self.data, full)
        return {h: self.data.oMf[f].translation.copy() for h, f in self.frame_ids.items()}

    def human_target(self, hand: str, names: tuple[str, ...], pts: np.ndarray) -> np.ndarray | None:
        """The hand's keypoint as retarget's target p_r (robot base frame), None if a point is missing."""
        m = self.maps[hand]
        idx = {n: i for i, n in enumerate(names)}
        if hand not in idx or m.descriptor.anchor not in idx:
            return None
        zero = np.zeros(3)
        return m.target(pts[idx[hand]], zero, pts[idx[m.descriptor.anchor]], zero)[0]


def tracking_mask(grid: np.ndarray, modes: list[tuple[int, str, str]], since_s: float) -> np.ndarray:
    """Grid instants at which the servo had been tracking for at least ``since_s`` (its status
    stream: each status holds until the next; a resume blends from the posture for blend_s)."""
    if not modes:
        return np.ones(len(grid), bool)
    t = np.array([m[0] for m in modes]) / 1e9
    tracking = np.array([m[1] == "tracking" for m in modes])
    k = np.clip(np.searchsorted(t, grid, side="right") - 1, 0, len(t) - 1)
    ok = tracking[k] & (grid >= t[0])
    # the start of the tracking run each instant belongs to: the last non-tracking status before it
    last_bad = np.maximum.accumulate(np.where(~tracking, t, -np.inf))
    began = np.where(np.isfinite(last_bad[k]), last_bad[k], t[0] - since_s)
    return ok & (grid - began >= since_s)


def analyse(rec: Recorder, kin: Kinematics, latency_s: float, since_s: float = 1.5,
            min_correlation: float = 0.99) -> dict[str, object]:
    """Per hand: window lags, residuals and stop overshoots, over the time the servo tracked."""
    with rec.lock:
        kps, states, modes = list(rec.keypoints), list(rec.states), list(rec.modes)
    states.sort(key=lambda s: s[0])
    t_r = np.array([s[0] for s in states]) / 1e9
    robot = [kin.hands(n, q) for _, n, q in states]
    out: dict[str, object] = {}
    for hand in HANDS:
        t_h, p_h = _human(kps, kin, hand, latency_s)
        if len(t_h) < 4 or len(t_r) < 4:
            out[hand] = ([], [])
            continue
        lo, hi = max(t_h[0], t_r[0]), min(t_h[-1], t_r[-1])
        grid = np.arange(lo, hi, DT)
        h = natural_spline(t_h, p_h, grid)
        r = resample(t_r, np.array([x[hand] for x in robot]), grid)
        valid = tracking_mask(grid, modes, since_s)
        lags = window_lags(grid, h, r, valid=valid, min_correlation=min_correlation)
        stops = [st for st in motion_stops(grid, h)
                 if valid[int(np.searchsorted(grid, st.t)):int(np.searchsorted(grid, st.t + 0.5))].all()]
        overs = [overshoot(grid, r, st) for st in stops]
        out[hand] = (lags, [o for o in overs if np.isfinite(o)])
    return out


def replay_sync(rec: Recorder, kin: Kinematics, latency_s: float, sync_argv: list[str]) -> dict[str, object]:
    """Sync alone, deterministic: the recorded keypoints fed to a :class:`Synchronizer` (options
    as ``--sync-args``) at their stamps, a frame built every 5 ms, each hand's frame target (scaled
    as retarget does) against the human's. The lag sync itself adds, without load or servo."""
    from kagami.runtime.config import parse  # the service's own option parsing
    from kagami.sync.service import SyncConfig, settings

    sync = Synchronizer(settings(parse(SyncConfig, sync_argv, env={})))
    kps = sorted(rec.keypoints, key=lambda k: k[0])
    if len(kps) < 8:
        return {h: ([], []) for h in HANDS}
    seq = 0
    out_t: list[float] = []
    out_p: dict[str, list[np.ndarray]] = {h: [] for h in HANDS}
    i = 0
    for now in range(kps[0][0], kps[-1][0], int(DT * 1e9)):
        while i < len(kps) and kps[i][0] <= now:
            stamp, names, pts = kps[i]
            msg = BodyKeypoints(header=Header(source="perception", seq=seq, stamp_ns=stamp, wall_ns=stamp),
                                names=list(names), points=pts.tolist(), confidence=[1.0] * len(names))
            sync.on_keypoints(msg, stamp, stamp)
            seq += 1
            i += 1
        built = sync.build(now)
        if built.body is None:
            continue
        names = tuple(built.body.names)
        targets = {h: kin.human_target(h, names, built.body.values) for h in HANDS}
        if all(v is not None and np.isfinite(v).all() for v in targets.values()):
            out_t.append(now / 1e9)
            for h in HANDS:
                out_p[h].append(targets[h])
    res: dict[str, object] = {}
    t_f = np.array(out_t)
    for hand in HANDS:
        t_h, p_h = _human(kps, kin, hand, latency_s)
        grid = np.arange(max(t_h[0], t_f[0]), min(t_h[-1], t_f[-1]), DT)
        h = natural_spline(t_h, p_h, grid)
        r = resample(t_f, np.array(out_p[hand]), grid)
        lags = window_lags(grid, h, r)
        res[hand] = (lags, [o for o in (overshoot(grid, r, st) for st in motion_stops(grid, h)) if np.isfinite(o)])
        # how smooth the targets are: |second difference| of the frames' hand target, m/s^2
        p = np.array(out_p[hand])
        res[f"{hand}_acc"] = (np.linalg.norm(np.diff(p, 2, axis=0), axis=1) / DT**2, np.linalg.norm(
            np.diff(h, 2, axis=0), axis=1) / DT**2)
    return res


def _human(kps: list, kin: Kinematics, hand: str, latency_s: float) -> tuple[np.ndarray, np.ndarray]:
    """The human's hand target p_r at the instants the person was there (stamp − sensor latency)."""
    rows = [((stamp / 1e9) - latency_s, kin.human_target(hand, names, pts)) for stamp, names, pts in kps]
    rows = sorted(((t, p) for t, p in rows if p is not None), key=lambda r: r[0])
    t_h = np.array([t for t, _ in rows])
    keep = np.concatenate([[True], np.diff(t_h) > 0]) if len(t_h) else np.array([], bool)
    return t_h[keep], np.array([p for _, p in rows])[keep]


def record(args: argparse.Namespace) -> tuple[Recorder, dict[str, float], dict[str, float], list[str]]:
    """Run the stack: the gesture window (body stream on from the start, as an operator standing in
    front of the camera), then the idle window (the stream stopped through ``perception/control``,
    the body part invalid, every service still ticking). Returns the recording, the CPU per
    service of both windows (% of a core) and the servo modes seen during the gesture window."""
    rec = Recorder()
    bus = TestBus()
    modes: list[str] = []
    bus.node.subscribe("human/keypoints", BodyKeypoints, rec.on_keypoints)
    bus.node.subscribe("robot/state", JointState, rec.on_state)
    bus.node.subscribe("robot/command", JointCommand, rec.on_command)
    last: list[str] = [""]

    def on_status(m: ServoStatus) -> None:
        last[0] = m.mode
        if rec.on.is_set():
            modes.append(f"{m.mode} ({m.reason})")

    bus.node.subscribe("servo/status", ServoStatus, on_status)
    bus.node.subscribe("servo/status", ServoStatus, rec.on_status)
    control = bus.publisher("perception/control", SourceControl)
    servo = bus.publisher("servo/command", ServoCommand)
    extra = {s: shlex.split(getattr(args, f"{s}_args")) for s in ("sync", "retarget", "servo", "sim", "perception")}
    stack: list[tuple[str, tuple[str, ...]]] = [
        ("sim", tuple(extra["sim"])), ("servo", tuple(extra["servo"])), ("retarget", tuple(extra["retarget"])),
        ("sync", tuple(extra["sync"])),
        ("perception", ("--body", args.body, "--body-rate-hz", str(args.body_rate_hz), "--latency-s",
                        str(args.latency_s), *(("--gesture", args.gesture) if args.gesture else ()),
                        *extra["perception"]))]
    if not args.no_console:
        stack.append(("console", ("--port", str(free_port()))))
    try:
        with running_stack(bus, stack) as procs:
            tracking_since = ready_by = time.monotonic()
            ready_by += 30.0
            while time.monotonic() < ready_by and time.monotonic() - tracking_since < args.settle_seconds:
                time.sleep(0.5)  # links up, the servo tracking, the arms on the operator's
                if last[0] != "tracking":
                    tracking_since = time.monotonic()
                if last[0] == "halted":  # a reference gone stale while the stack started: as an operator, resume
                    servo.put(ServoCommand(header=servo.header(), action="resume", reason="bench/lag start-up"))
            meter = CpuMeter(procs)
            rec.on.set()
            end = time.monotonic() + args.seconds
            while time.monotonic() < end:
                time.sleep(0.5)
                if last[0] in ("floating", "halted"):  # a contact (the idle hand at the thigh, the torso at
                    # its pitch stop) or a stale reference: the operator resumes; that time is left out
                    servo.put(ServoCommand(header=servo.header(), action="resume", reason="bench/lag"))
            rec.on.clear()
            cpu_gesture = meter.percent()
            deadline = time.monotonic() + 10
            while not control.matched() and time.monotonic() < deadline:
                time.sleep(0.05)
            control.put(SourceControl(header=control.header(), action="stop"))
            time.sleep(1.0)  # the body part times out in sync (0.5 s), the arms hold
            _, cpu_idle = measure_window(procs, args.idle_seconds, threading.Event())
    finally:
        bus.close()
    return rec, cpu_idle, cpu_gesture, modes


def save(path: str, rec: Recorder) -> None:
    """The raw recording as .npz (names are the same in every message of a stream)."""
    kp_names = rec.keypoints[0][1] if rec.keypoints else ()
    st_names = rec.states[0][1] if rec.states else ()
    keys = [k for k in rec.cmd_stamp if k in rec.kp_stamp]
    np.savez_compressed(
        path, kp_t=np.array([k[0] for k in rec.keypoints], np.int64), kp_names=np.array(kp_names),
        kp_pts=np.array([k[2] for k in rec.keypoints if k[1] == kp_names]).reshape(-1, len(kp_names), 3),
        st_t=np.array([s[0] for s in rec.states], np.int64), st_names=np.array(st_names),
        st_q=np.array([s[2] for s in rec.states if s[1] == st_names]).reshape(-1, len(st_names)),
        trace_ns=np.array([rec.cmd_stamp[k] - rec.kp_stamp[k] for k in keys], np.int64),
        mode_t=np.array([m[0] for m in rec.modes], np.int64), mode=np.array([m[1] for m in rec.modes]))


def load(path: str) -> Recorder:
    """A recording written by :func:`save`."""
    d = np.load(path)
    rec = Recorder()
    kn, sn = tuple(str(x) for x in d["kp_names"]), tuple(str(x) for x in d["st_names"])
    rec.keypoints = [(int(t), kn, p) for t, p in zip(d["kp_t"], d["kp_pts"])]
    rec.states = [(int(t), sn, q) for t, q in zip(d["st_t"], d["st_q"])]
    rec.kp_stamp = {("trace", i): 0 for i in range(len(d["trace_ns"]))}
    rec.cmd_stamp = {("trace", i): int(v) for i, v in enumerate(d["trace_ns"])}
    rec.modes = [(int(t), str(m), "") for t, m in zip(d["mode_t"], d["mode"])]
    return rec


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--seconds", type=float, default=20.0, help="gesture (measurement) window, s")
    parser.add_argument("--idle-seconds", type=float, default=5.0, help="idle window (body stream stopped), s")
    parser.add_argument("--settle-seconds", type=float, default=4.0, help="before the gesture window, s")
    parser.add_argument("--body-rate-hz", type=float, default=14.0, help="perception's body stream rate (14 or 30)")
    parser.add_argument("--latency-s", type=float, default=0.03,
                        help="perception sensor model latency: frames show the person this long ago (s)")
    parser.add_argument("--body", default="synthetic", help="perception body source: synthetic or bvh:FILE")
    parser.add_argument("--gesture", default="", help="synthetic: one gesture (empty: the demonstrator's cycle)")
    parser.add_argument("--profile", default="talos")
    parser.add_argument("--no-console", action="store_true", help="leave the console out of the stack")
    parser.add_argument("--min-correlation", type=float, default=0.99,
                        help="windows whose best shift correlates less are left out: the robot did not follow the "
                             "shape there (hands kept apart by the collision guard, a joint at its limit)")
    parser.add_argument("--save", default="", help="also write the raw recording to this .npz")
    parser.add_argument("--load", default="", help="analyse a recording written by --save (no stack)")
    for svc in ("sync", "retarget", "servo", "sim", "perception"):
        parser.add_argument(f"--{svc}-args", default="", help=f"extra options of {svc} (one string)")
    args = parser.parse_args()

    kin = Kinematics(args.profile)
    modes: list[str] = []
    cpu_idle: dict[str, float] = {}
    cpu_gesture: dict[str, float] = {}
    if args.load:
        rec = load(args.load)
    else:
        rec, cpu_idle, cpu_gesture, modes = record(args)
        if args.save:
            save(args.save, rec)

    res = analyse(rec, kin, args.latency_s, min_correlation=args.min_correlation)
    rep = replay_sync(rec, kin, args.latency_s, shlex.split(args.sync_args))
    rl = np.array([w.lag for hand in HANDS for w in rep[hand][0]]) * 1e3
    rr = np.concatenate([w.residual for hand in HANDS for w in rep[hand][0]] or [np.zeros(0)]) * 1e3
    ro = np.array([o for hand in HANDS for o in rep[hand][1]]) * 1e3
    ra = np.concatenate([rep[f"{hand}_acc"][0] for hand in HANDS if f"{hand}_acc" in rep] or [np.zeros(0)])
    ha = np.concatenate([rep[f"{hand}_acc"][1] for hand in HANDS if f"{hand}_acc" in rep] or [np.zeros(0)])
    lags = np.array([w.lag for hand in HANDS for w in res[hand][0]]) * 1e3
    resid = np.concatenate([w.residual for hand in HANDS for w in res[hand][0]] or [np.zeros(0)]) * 1e3
    overs = np.array([o for hand in HANDS for o in res[hand][1]]) * 1e3
    print(f"body {args.body} at {args.body_rate_hz:g} Hz, sensor latency {args.latency_s * 1e3:.0f} ms, "
          f"{len(rec.keypoints)} keypoints, {len(rec.states)} states")
    print(f"{'hand':<12} {'windows':>7} {'lag p50 ms':>10} {'lag p95 ms':>10} {'resid p50 mm':>12} "
          f"{'resid p95 mm':>12} {'stops':>5} {'overshoot max mm':>16}")
    for hand in HANDS:
        ws, ov = res[hand]
        lg = np.array([w.lag for w in ws]) * 1e3
        rs = np.concatenate([w.residual for w in ws]) * 1e3 if ws else np.zeros(0)
        f = (lambda a, q: f"{np.percentile(a, q):.1f}" if a.size else "-")  # noqa: E731
        print(f"{hand:<12} {len(ws):>7} {f(lg, 50):>10} {f(lg, 95):>10} {f(rs, 50):>12} {f(rs, 95):>12} "
              f"{len(ov):>5} {(f'{max(ov) * 1e3:.1f}' if ov else '-'):>16}")
    with rec.lock:
        trace = np.array([(rec.cmd_stamp[k] - rec.kp_stamp[k]) / 1e6 for k in rec.cmd_stamp if k in rec.kp_stamp])
    left = sorted({m for m in modes if not m.startswith("tracking")})
    with rec.lock:
        grid = np.arange(rec.states[0][0], rec.states[-1][0], DT * 1e9) / 1e9 if rec.states else np.zeros(0)
        tracked = float(tracking_mask(grid, rec.modes, 1.5).mean()) if grid.size else 0.0
    state_hz = len(rec.states) / args.seconds if not args.load else float("nan")
    if state_hz < 150:
        print(f"WARNING: robot/state came at {state_hz:.0f} Hz (200 expected): the machine is starved", file=sys.stderr)
    if left:
        print(f"the servo left tracking during the gesture window (resumed; the time until 1.5 s after the "
              f"resume is left out): {'; '.join(left)}")
    print(f"share of the gesture window analysed (servo tracking for 1.5 s): {tracked:.0%}")
    if cpu_idle:
        print("CPU per service, idle (% of a core): " + ", ".join(f"{k} {v:.0f}" for k, v in cpu_idle.items()))
        print("CPU per service, gesture (% of a core): " + ", ".join(f"{k} {v:.0f}" for k, v in cpu_gesture.items()))

    def pct(a: np.ndarray, q: float) -> str:
        return f"{np.percentile(a, q):.1f}" if a.size else "nan"

    print(f"sync alone, replayed ({args.sync_args or 'defaults'}): lag p50 {pct(rl, 50)} ms, p95 {pct(rl, 95)} ms, "
          f"residual p50 {pct(rr, 50)} mm, p95 {pct(rr, 95)} mm, overshoot p95 {pct(ro, 95)} mm ({rl.size} windows); "
          f"target acceleration p99 {pct(ra, 99)} m/s² (the human's {pct(ha, 99)})")
    print(f"BENCH lag lag_ms_p50={pct(lags, 50)} lag_ms_p95={pct(lags, 95)} residual_mm_p50={pct(resid, 50)} "
          f"overshoot_mm_p95={pct(overs, 95)} trace_ms_p99={pct(trace, 99)} "
          f"stack_cpu_idle={sum(cpu_idle.values()) / 100:.2f} stack_cpu_gesture={sum(cpu_gesture.values()) / 100:.2f} "
          f"body_hz={args.body_rate_hz:g} windows={lags.size} stops={overs.size} tracked={tracked:.2f} state_hz={state_hz:.0f}")
    return 0 if lags.size and not state_hz < 150 else 1


if __name__ == "__main__":
    sys.exit(main())
