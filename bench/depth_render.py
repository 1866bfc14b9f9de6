"""Simulated time-of-flight camera: time to render and to add the sensor noise to one 320x240 frame.

Usage: ``.venv/bin/python bench/depth_render.py [--frames N] [--clip PATH] [--fps F]``. Plays the
shared CMU wave clip (``../shared/data/mocap`` or ``$KAGAMI_SHARED_DATA``; ``--clip`` for another)
at 30 Hz through the simulated camera, or, when the clip is absent, the synthetic demonstrator
(no data needed), and times per frame (wall clock, ``time.perf_counter``):

* ``render``: posing the body volumes and MuJoCo's offscreen depth render (EGL; with software
  Mesa the rasteriser may use more than one thread, so this is wall time, not one core's);
* ``noise``: the default ToF noise model (flying pixels, range noise, range gate, dropouts).

Last line: ``BENCH depth-render render_ms_p50=... noise_ms_p50=... fps=...`` (``fps`` = 1000 /
(render p50 + noise p50)). Finishes within a minute (default 150 frames).
"""

from __future__ import annotations

import argparse
import os
import time
from pathlib import Path

import numpy as np

from kagami.perception import bvh
from kagami.perception.depthsim import DepthSimulator, frame_times
from kagami.perception.humanbody import Skeleton, clip_skeleton, synthetic_skeleton
from kagami.perception.tofnoise import ToFNoise, apply_noise

REPO = Path(__file__).resolve().parents[1]
DATA = Path(os.environ.get("KAGAMI_SHARED_DATA", REPO.parent / "shared" / "data"))
CLIP = DATA / "mocap" / "cmu" / "141_16_wave_hello.bvh"


def pct(values: list[float], q: float) -> float:
    return float(np.percentile(values, q)) if values else float("nan")


def skeleton(clip: Path, fps: float | None) -> Skeleton:
    if clip.is_file():
        print(f"clip: {clip.name} at {fps or 'header'} fps")
        return clip_skeleton(bvh.load_bvh(clip, fps=fps))
    print(f"clip {clip.name} absent: the synthetic demonstrator instead")
    return synthetic_skeleton()


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--frames", type=int, default=150, help="frames to time [default: 150]")
    ap.add_argument("--clip", type=Path, default=CLIP, help="BVH clip [default: the shared CMU wave clip]")
    ap.add_argument("--fps", type=float, default=60.0, help="clip frame-rate override [default: 60, for CMU]")
    args = ap.parse_args()
    sk = skeleton(args.clip, args.fps)
    duration = sk.duration if sk.duration is not None else args.frames / 30.0
    times = frame_times(duration, 30.0)
    noise, rng = ToFNoise(), np.random.default_rng(0)
    render_ms: list[float] = []
    noise_ms: list[float] = []
    t_setup = time.perf_counter()
    with DepthSimulator(noise="none") as sim:
        print(f"renderer set up in {(time.perf_counter() - t_setup) * 1e3:.0f} ms "
              f"({sim.intrinsics.width}x{sim.intrinsics.height}, hfov {sim.intrinsics.hfov_deg:.0f}°)")
        sim.render_clean(sk.at(0.0))  # warm-up (first render compiles shaders)
        ray_scale = sim.intrinsics.ray_scale()
        for k in range(args.frames):
            points = sk.at(float(times[k % len(times)]))
            t0 = time.perf_counter()
            clean = sim.render_clean(points)
            t1 = time.perf_counter()
            noisy = apply_noise(clean, noise, rng, ray_scale)
            t2 = time.perf_counter()
            render_ms.append((t1 - t0) * 1e3)
            noise_ms.append((t2 - t1) * 1e3)
    assert noisy.shape == clean.shape
    r50, n50 = pct(render_ms, 50), pct(noise_ms, 50)
    print(f"render: p50 {r50:.2f} ms, p90 {pct(render_ms, 90):.2f} ms, p99 {pct(render_ms, 99):.2f} ms "
          f"({len(render_ms)} frames)")
    print(f"noise:  p50 {n50:.2f} ms, p90 {pct(noise_ms, 90):.2f} ms, p99 {pct(noise_ms, 99):.2f} ms")
    print(f"BENCH depth-render render_ms_p50={r50:.2f} noise_ms_p50={n50:.2f} fps={1e3 / (r50 + n50):.1f}")


if __name__ == "__main__":
    main()
