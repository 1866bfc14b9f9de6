"""``kagami retarget CLIP.bvh --robot talos --out motion.npz``: retarget a mocap clip offline.

Reads the clip with the perception BVH reader, resamples its keypoints to ``--rate`` Hz in the
human frame, runs the service's CCLIK pipeline once per frame, prints the quality metrics and ends
with ``BENCH retarget-clip hand_err_mm_p50=... hand_err_mm_p95=... limit_violations=...
min_self_dist_mm=... frames_per_s=...``. ``--out`` writes the joint trajectory (.npz).
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

import numpy as np

from kagami.retarget.native import BACKENDS
from kagami.robot import ProfileError, list_profiles, load_profile


def _parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(prog="kagami retarget", description=__doc__,
                                formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("clip", help="BVH motion capture file")
    p.add_argument("--robot", default="talos", help=f"robot profile name ({', '.join(list_profiles())}) or a .toml path")
    p.add_argument("--out", default="", help="write the joint trajectory to this .npz file")
    p.add_argument("--rate", type=float, default=200.0, help="retargeting rate in Hz [200]")
    p.add_argument("--fps", type=float, default=None, help="override the clip's frame rate (CMU: 60)")
    p.add_argument("--anchor", choices=("first", "follow"), default="follow",
                   help="human frame origin: fixed at the first frame, or following the feet [follow]")
    p.add_argument("--profile-lengths", action="store_true",
                   help="scale with the profile's human limb lengths instead of the clip's own")
    p.add_argument("--distance-every", type=int, default=1, help="independent exact all-pair self-distance every n-th frame [1]")
    p.add_argument("--backend", choices=BACKENDS, default="auto",
                   help="CCLIK step: compiled, the Python reference, or compiled when it loads [auto]")
    return p


def run(clip_path: Path, robot: str, rate: float, fps: float | None, anchor: str, measure_human: bool,
        distance_every: int, backend: str = "auto"):  # noqa: ANN201 - returns ClipResult
    from kagami.perception.bvh import descriptor_track, load_bvh
    from kagami.robot.model import build_model

    from .track import retarget_track

    profile = load_profile(robot)
    clip = load_bvh(clip_path, fps=fps)
    track = descriptor_track(clip, rate, anchor=anchor)  # type: ignore[arg-type]
    model = build_model(profile)
    return retarget_track(model, track.names, track.points, rate, measure_human=measure_human,
                          distance_every=max(1, distance_every), backend=backend)


def main(argv: list[str] | None = None) -> int:
    args = _parser().parse_args(argv)
    path = Path(args.clip)
    if not path.is_file():
        print(f"kagami retarget: {path} does not exist", file=sys.stderr)
        return 2
    if not (args.rate > 0):
        print("kagami retarget: --rate must be positive", file=sys.stderr)
        return 2
    try:
        result = run(path, args.robot, args.rate, args.fps, args.anchor, not args.profile_lengths,
                     args.distance_every, args.backend)
    except (ProfileError, RuntimeError) as exc:  # RuntimeError: --backend native without the compiled step
        print(f"kagami retarget: {exc}", file=sys.stderr)
        return 2
    except ValueError as exc:  # BVHError is a ValueError
        print(f"kagami retarget: cannot read {path.name}: {exc}", file=sys.stderr)
        return 1
    m = result.metrics()
    print(f"{path.name}: {int(m['frames'])} frames at {args.rate:g} Hz on {args.robot}")
    for key in ("hand_err_mm_p50", "hand_err_mm_p95", "elbow_err_mm_p50", "elbow_err_mm_p95", "limit_violations",
                "min_self_dist_mm", "peak_qd", "step_ms_p50", "step_ms_p99", "guard_acts", "limit_clamps"):
        print(f"  {key:18s} {m[key]:10.3f}")
    if args.out:
        np.savez_compressed(args.out, names=np.array(result.names), times=result.times, q=result.q, qd=result.qd,
                            qdd=result.qdd, descriptor_names=np.array(result.descriptor_names),
                            targets=result.targets, positions=result.positions, metrics=json.dumps(m))
        print(f"  wrote {args.out}")
    print(f"BENCH retarget-clip hand_err_mm_p50={m['hand_err_mm_p50']:.2f} hand_err_mm_p95={m['hand_err_mm_p95']:.2f} "
          f"limit_violations={int(m['limit_violations'])} min_self_dist_mm={m['min_self_dist_mm']:.2f} "
          f"frames_per_s={m['frames_per_s']:.0f}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
