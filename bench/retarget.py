"""Retarget benchmark: CCLIK step time and retargeting quality on the shared mocap clips.

Runs the service's pipeline (scaling + CCLIK + safety guard, all self-collision pairs of the
profile) once per frame at 200 Hz on every BVH clip under ../shared/data/mocap (skipped when
absent; a synthetic two-arm motion is timed instead) and prints one table: hand and elbow position
error after scaling (p50/p95, mm), joint-limit violations, minimum exact self-distance over the
clip, peak joint velocity, the time of the CCLIK step (``step``: Eqs. 1-18 and the guard, timed by
the step itself) and of the whole per-frame pipeline (``frame``: frame checks, scaling, head and the
step; what session 1 reported as the step). Ends with
``BENCH retarget step_ms_p50=... step_ms_p99=... limit_violations=... min_self_dist_mm=...
hand_err_mm_p50=... hand_err_mm_p95=... frame_ms_p50=... frame_ms_p99=... frame_cpu_ms_p50=...
backend=native python_step_ms_p50=... speedup=...``: the compiled step is timed and measured, and the
Python reference step is timed on the same clips for the speedup (``--no-reference`` skips it).

    .venv/bin/python bench/retarget.py [--robot talos] [--rate 200] [--distance-every 20] [--backend auto]
"""

from __future__ import annotations

import argparse
import sys
import time
from dataclasses import replace
from pathlib import Path

import numpy as np

from kagami.clip.track import ClipResult, retarget_track
from kagami.retarget.native import BACKENDS
from kagami.robot import build_model, load_profile

REPO = Path(__file__).resolve().parents[1]
MOCAP = REPO.parent / "shared" / "data" / "mocap"
FPS_OVERRIDE = {"cmu": 60.0}  # the CMU header says 120 fps; the motion looks natural at ~60 (data README)


def synthetic(rate: float, seconds: float = 5.0) -> tuple[tuple[str, ...], np.ndarray]:
    """Two arms circling in front of the body (human frame), for timing when no clip is present."""
    t = np.arange(int(seconds * rate)) / rate
    names = ("left_shoulder", "right_shoulder", "left_elbow", "right_elbow", "left_wrist", "right_wrist")
    pts = np.zeros((len(t), len(names), 3))
    for side, y in ((0, 0.18), (1, -0.18)):
        sh = np.array([0.0, y, 1.45])
        phase = 2 * np.pi * 0.5 * t + side * np.pi
        wrist = sh + np.stack([0.30 + 0.1 * np.cos(phase), np.full_like(t, y * 0.3), -0.25 + 0.15 * np.sin(phase)], 1)
        elbow = sh + 0.5 * (wrist - sh) + np.array([-0.05, y * 0.2, -0.08])
        pts[:, side] = sh
        pts[:, 2 + side] = elbow
        pts[:, 4 + side] = wrist
    return names, pts


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--robot", default="talos")
    ap.add_argument("--rate", type=float, default=200.0)
    ap.add_argument("--distance-every", type=int, default=20,
                    help="independent exact all-pair distance every n-th frame (the guard's own exact "
                         "distances of near pairs are used on every frame)")
    ap.add_argument("--backend", choices=BACKENDS, default="auto",
                    help="CCLIK step timed and measured: compiled (native), the Python reference, or auto [auto]")
    ap.add_argument("--no-reference", action="store_true",
                    help="skip timing the Python reference step on the same clips (for the speedup)")
    ap.add_argument("--velocity-scale", type=float, default=1.0,
                    help="multiply the profile's joint velocity limits (what-if: how much error is velocity saturation)")
    args = ap.parse_args(argv)
    t_start = time.perf_counter()
    profile = load_profile(args.robot)
    robot = build_model(profile)
    if args.velocity_scale != 1.0:
        profile = replace(profile, velocity_limits={k: v * args.velocity_scale for k, v in profile.velocity_limits.items()})
        robot = replace(robot, profile=profile)
        print(f"velocity limits x{args.velocity_scale:g} (what-if run, not the robot's real limits)")
    print(f"robot {profile.name}: {len(profile.ik_joints)} IK joints, {len(robot.pairs)} self-collision pairs, "
          f"{args.rate:g} Hz, model built in {time.perf_counter() - t_start:.1f} s")

    runs: list[tuple[str, ClipResult]] = []
    tracks: list[tuple[tuple[str, ...], np.ndarray]] = []
    clips = sorted(MOCAP.glob("**/*.bvh")) if MOCAP.is_dir() else []
    if clips:
        from kagami.perception.bvh import descriptor_track, load_bvh
        for path in clips:
            fps = FPS_OVERRIDE.get(path.parent.name)
            track = descriptor_track(load_bvh(path, fps=fps), args.rate, anchor="follow")
            runs.append((path.stem, retarget_track(robot, track.names, track.points, args.rate,
                                                   distance_every=args.distance_every, backend=args.backend)))
            tracks.append((track.names, track.points))
    else:
        print(f"no mocap clips under {MOCAP} (skipped); timing a synthetic two-arm motion instead")
        names, pts = synthetic(args.rate)
        runs.append(("synthetic", retarget_track(robot, names, pts, args.rate, distance_every=args.distance_every,
                                                 backend=args.backend)))
        tracks.append((names, pts))
    backend = runs[0][1].backend
    print(f"CCLIK step: {backend}")

    head = (f"{'clip':44s} {'frames':>6s} {'hand p50':>8s} {'hand p95':>8s} {'elb p50':>8s} {'elb p95':>8s} "
            f"{'viol':>4s} {'min d mm':>8s} {'peak qd':>7s} {'step p50':>8s} {'step p99':>8s} {'frame p50':>9s} {'guard':>5s}")
    print(head)
    print("-" * len(head))
    for name, r in runs:
        m = r.metrics()
        print(f"{name[:44]:44s} {int(m['frames']):6d} {m['hand_err_mm_p50']:8.2f} {m['hand_err_mm_p95']:8.2f} "
              f"{m['elbow_err_mm_p50']:8.2f} {m['elbow_err_mm_p95']:8.2f} {int(m['limit_violations']):4d} "
              f"{m['min_self_dist_mm']:8.2f} {m['peak_qd']:7.2f} {m['cclik_ms_p50']:8.3f} {m['cclik_ms_p99']:8.3f} "
              f"{m['step_ms_p50']:9.3f} {int(m['guard_acts']):5d}")
    steps = np.concatenate([r.step_s for _, r in runs]) * 1e3
    cpu = np.concatenate([r.step_cpu_s for _, r in runs]) * 1e3
    cclik = np.concatenate([r.cclik_s for _, r in runs]) * 1e3
    hand = np.concatenate([r.errors(("left_wrist", "right_wrist")) for _, r in runs]) * 1e3
    viol = sum(r.limit_violations for _, r in runs)
    min_d = min(float(np.min(r.min_distance)) for _, r in runs if len(r.min_distance)) * 1e3
    print(f"all: {len(steps)} frames, frame ms p50 {np.median(steps):.3f} p95 {np.percentile(steps, 95):.3f} "
          f"p99 {np.percentile(steps, 99):.3f} (wall); CPU p50 {np.median(cpu):.3f} p99 {np.percentile(cpu, 99):.3f}; "
          f"total {time.perf_counter() - t_start:.1f} s")
    print(f"CCLIK step alone (Eqs. 1-18 + guard): p50 {np.median(cclik):.3f} p99 {np.percentile(cclik, 99):.3f} ms; "
          f"the whole per-frame pipeline (checks, scaling, head, CCLIK): p50 {np.median(steps):.3f} ms")
    extra = ""
    if backend == "native" and not args.no_reference:
        # the Python reference step on the same clips (same frames, metrics not reported)
        ref = np.concatenate([retarget_track(robot, n, pts, args.rate, distance_every=10**9, backend="python").cclik_s
                              for n, pts in tracks]) * 1e3
        ratio = np.median(ref) / np.median(cclik)
        print(f"Python reference step on the same clips: p50 {np.median(ref):.3f} ms; compiled step {ratio:.1f}x faster")
        extra = f" python_step_ms_p50={np.median(ref):.3f} speedup={ratio:.2f}"
    print(f"BENCH retarget step_ms_p50={np.median(cclik):.3f} step_ms_p99={np.percentile(cclik, 99):.3f} "
          f"limit_violations={viol} min_self_dist_mm={min_d:.2f} hand_err_mm_p50={np.median(hand):.2f} "
          f"hand_err_mm_p95={np.percentile(hand, 95):.2f} frame_ms_p50={np.median(steps):.3f} "
          f"frame_ms_p99={np.percentile(steps, 99):.3f} frame_cpu_ms_p50={np.median(cpu):.3f} backend={backend}{extra}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
