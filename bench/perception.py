"""Perception benchmark: face tracking FPS at 640x480 on one core, BVH clip -> keypoints throughput.

Usage: ``.venv/bin/python bench/perception.py [--seconds S]``. Rates are per CPU second of the
measuring thread (``time.thread_time``, one core, OpenCV limited to one thread), so a loaded
machine does not distort them; wall-clock figures are printed beside them. Uses the real photographs and
motion capture under ../shared/data (skips a part, printing why, when they are absent).
Last line: ``BENCH perception face_fps=... bvh_frames_per_s=... detect_fps=... face_ms_p99=...``.
"""

from __future__ import annotations

import argparse
import math
import os
import time
from pathlib import Path

import numpy as np

REPO = Path(__file__).resolve().parents[1]
DATA = Path(os.environ.get("KAGAMI_SHARED_DATA", REPO.parent / "shared" / "data"))


def pct(values: list[float], q: float) -> float:
    return float(np.percentile(values, q)) if values else float("nan")


def bench_face(seconds: float) -> tuple[float, float, float]:
    import cv2

    from kagami.perception.face import FaceTracker, TrackerConfig, detect_faces, load_cascade

    cv2.setNumThreads(1)
    photo = DATA / "faces" / "skimage_astronaut.png"
    img = cv2.imread(str(photo)) if photo.exists() else None
    if img is None:
        print(f"face: {photo.relative_to(DATA.parent.parent) if DATA in photo.parents else photo} absent, skipped")
        return float("nan"), float("nan"), float("nan")
    frames = []
    for k in range(120):  # a face moving like a turning head: ±40 px, ±20 px
        M = np.float32([[1, 0, 64 + 40 * math.sin(k / 9)], [0, 1, -16 + 20 * math.sin(k / 13)]])
        frames.append(cv2.warpAffine(img, M, (640, 480), borderMode=cv2.BORDER_REPLICATE))
    tracker = FaceTracker()
    times: list[float] = []
    cpu: list[float] = []
    tracked = 0
    end = time.perf_counter() + seconds
    k = 0
    while time.perf_counter() < end:
        t0, c0 = time.perf_counter(), time.thread_time()
        obs = tracker.update(frames[k % len(frames)])
        cpu.append(time.thread_time() - c0)
        times.append(time.perf_counter() - t0)
        tracked += obs.tracked
        k += 1
    ms, cms = [t * 1e3 for t in times], [t * 1e3 for t in cpu]
    fps, wall_fps = len(cpu) / sum(cpu), len(times) / sum(times)
    print(f"face tracking 640x480, 1 thread: {len(times)} frames, {tracked} tracked")
    print(f"  CPU time per frame (this thread): p50 {pct(cms, 50):.2f} ms, p90 {pct(cms, 90):.2f} ms, "
          f"p99 {pct(cms, 99):.2f} ms -> {fps:.0f} FPS on one core")
    print(f"  wall time per frame (includes time other processes took): p50 {pct(ms, 50):.2f} ms, "
          f"p99 {pct(ms, 99):.2f} ms -> {wall_fps:.0f} FPS")
    cascade, cfg = load_cascade(TrackerConfig().cascade), TrackerConfig()
    det: list[float] = []
    gray = [cv2.cvtColor(f, cv2.COLOR_BGR2GRAY) for f in frames[:20]]
    end = time.perf_counter() + seconds / 2
    while time.perf_counter() < end:
        c0 = time.thread_time()
        detect_faces(cascade, gray[len(det) % len(gray)], cfg)
        det.append(time.thread_time() - c0)
    dms = [t * 1e3 for t in det]
    detect_fps = len(det) / sum(det)
    print(f"face acquisition (whole-frame detection), CPU time: p50 {pct(dms, 50):.2f} ms, p99 {pct(dms, 99):.2f} ms, "
          f"{detect_fps:.0f} FPS")
    return fps, detect_fps, pct(cms, 99)


def bench_bvh(seconds: float) -> float:
    from kagami.perception import bvh

    clips = sorted((DATA / "mocap").rglob("*.bvh")) if (DATA / "mocap").is_dir() else []
    if not clips:
        print("bvh: ../shared/data/mocap absent, skipped")
        return float("nan")
    texts = {p: p.read_text() for p in clips}
    total_frames, total_s = 0, 0.0
    per: dict[str, list[float]] = {p.name: [] for p in clips}
    end = time.perf_counter() + seconds
    while time.perf_counter() < end:
        for p, text in texts.items():
            t0 = time.thread_time()
            clip = bvh.parse_bvh(text, source=p.name)
            track = bvh.descriptor_track(clip, 14.0)
            dt = time.thread_time() - t0
            assert np.isfinite(track.points).all()
            per[p.name].append(dt * 1e3)
            total_frames += clip.n_frames
            total_s += dt
    for name, ms in per.items():
        print(f"bvh {name}: parse + FK + human frame + 14 Hz resampling, CPU time p50 {pct(ms, 50):.2f} ms "
              f"(p90 {pct(ms, 90):.2f} ms, {len(ms)} runs)")
    rate = total_frames / total_s
    print(f"bvh throughput: {rate:.0f} clip frames per CPU second ({total_frames} frames)")
    return rate


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--seconds", type=float, default=8.0, help="time per measurement [default: 8]")
    args = ap.parse_args()
    face_fps, detect_fps, p99 = bench_face(args.seconds)
    bvh_rate = bench_bvh(args.seconds / 2)
    print(f"BENCH perception face_fps={face_fps:.1f} bvh_frames_per_s={bvh_rate:.0f} "
          f"detect_fps={detect_fps:.1f} face_ms_p99={p99:.2f}")


if __name__ == "__main__":
    main()
