"""``kagami sim info | push | render``: look at the simulated robot from a terminal.

* ``info``: the MuJoCo model of a profile (joints, limits, torque limits, collision pairs, bodies);
* ``push BODY FX FY FZ``: publish an ExternalWrench to a running sim (a person pushing the arm);
* ``render``: render RGB (PNG) and depth (NumPy ``.npy``, metres) images of the reference posture
  offscreen (``MUJOCO_GL=egl`` by default).

Exit codes: 0 ok, 1 runtime failure (nobody listening, rendering failed), 2 usage errors.
"""

from __future__ import annotations

import argparse
import json
import os
import sys
import time
from collections.abc import Sequence
from pathlib import Path

import numpy as np


def _profile(name: str):  # noqa: ANN202 - RobotProfile
    from kagami.robot import ProfileError, load_profile

    try:
        return load_profile(name)
    except ProfileError as exc:
        raise SystemExit(f"kagami sim: {exc}") from None


def info_main(argv: Sequence[str]) -> int:
    parser = argparse.ArgumentParser(prog="kagami sim info", description="Describe the MuJoCo model of a profile.")
    parser.add_argument("--profile", default="talos", help="robot profile name or .toml path [talos]")
    parser.add_argument("--scene", action="store_true", help="include the table scene")
    parser.add_argument("--json", action="store_true", help="print JSON instead of text")
    args = parser.parse_args(list(argv))
    from .model import build_model

    sim = build_model(_profile(args.profile), scene=args.scene)
    m = sim.model
    out = {
        "profile": args.profile, "timestep_s": m.opt.timestep, "bodies": m.nbody, "geoms": m.ngeom,
        "joints": [{"name": n, "lower": float(sim.lower[i]), "upper": float(sim.upper[i]),
                    "velocity_limit": float(sim.velocity_limit[i]), "torque_limit": float(sim.unit.tau_max[i])}
                   for i, n in enumerate(sim.joints)],
        "hands": {s: [sim.joints[i] for i in h.index] for s, h in sim.hands.items()},
        "locked": dict(sim.locked), "self_collision_pairs": len(sim.self_pairs),
        "dropped_pairs": [list(p) for p in sim.dropped_pairs], "objects": list(sim.objects),
    }
    if args.json:
        print(json.dumps(out, indent=2))
        return 0
    print(f"{args.profile}: {len(sim.joints)} position control units, dt {m.opt.timestep * 1e3:g} ms, "
          f"{m.nbody} bodies, {m.ngeom} geoms, {len(sim.self_pairs)} self-collision pairs")
    for j in out["joints"]:
        print(f"  {j['name']:<24} [{j['lower']:+.3f}, {j['upper']:+.3f}] rad  |qd| <= {j['velocity_limit']:.2f} rad/s  "
              f"|tau| <= {j['torque_limit']:g} N m")
    print(f"  hands: {out['hands']}")
    if sim.objects:
        print(f"  scene objects: {', '.join(sim.objects)}")
    return 0


def push_main(argv: Sequence[str]) -> int:
    from kagami.runtime import tool_node, tool_parser
    from kagami.protocol import DecodeError, ExternalWrench, decode, encode

    parser = tool_parser("sim push", "Push a robot body of a running sim (publishes an ExternalWrench on sim/wrench).")
    parser.add_argument("body", help="robot link, e.g. gripper_left_base_link")
    parser.add_argument("force", nargs=3, type=float, metavar="F", help="force x y z, newtons, world frame")
    parser.add_argument("--torque", nargs=3, type=float, default=[0.0, 0.0, 0.0], metavar="T", help="torque, N m")
    parser.add_argument("--duration", type=float, default=0.5, help="seconds (simulated) [0.5]")
    parser.add_argument("--wait", type=float, default=3.0, help="seconds to wait for the sim to listen [3]")
    args = parser.parse_args(list(argv))
    try:
        msg_args = dict(body=args.body, force=list(args.force), torque=list(args.torque), duration_s=args.duration)
        node = tool_node(args, "sim-push")
    except ValueError as exc:
        print(f"kagami sim push: {exc}", file=sys.stderr)
        return 2
    try:
        pub = node.publisher("sim/wrench", ExternalWrench)
        try:
            msg = ExternalWrench(header=pub.header(), **msg_args)
            decode(encode(msg), ExternalWrench)  # field constraints are checked when decoding
        except (ValueError, TypeError, DecodeError) as exc:
            print(f"kagami sim push: invalid wrench: {exc}", file=sys.stderr)
            return 2
        if not pub.wait_matched(args.wait):
            print(f"kagami sim push: no sim is listening on {pub.key} (is it running?)", file=sys.stderr)
            return 1
        time.sleep(0.1)
        pub.put(msg)
        print(f"pushed {args.body} with {args.force} N for {args.duration} s")
        return 0
    finally:
        node.close()


def render_main(argv: Sequence[str]) -> int:
    parser = argparse.ArgumentParser(prog="kagami sim render",
                                     description="Render RGB (.png) and depth (.npy, metres) offscreen.")
    parser.add_argument("--profile", default="talos", help="robot profile name or .toml path [talos]")
    parser.add_argument("--scene", action="store_true", help="include the table scene")
    parser.add_argument("--view", default="overview", help="overview or head [overview]")
    parser.add_argument("--size", default="320x240", help="WIDTHxHEIGHT [320x240]")
    parser.add_argument("--settle", type=float, default=0.5, help="simulate this long before rendering, s [0.5]")
    parser.add_argument("--out", type=Path, default=Path("."), help="output folder [.]")
    args = parser.parse_args(list(argv))
    try:
        width, height = (int(x) for x in args.size.lower().split("x"))
    except ValueError:
        print(f"kagami sim render: --size must look like 320x240, got {args.size!r}", file=sys.stderr)
        return 2
    os.environ.setdefault("MUJOCO_GL", "egl")  # before MuJoCo is imported
    from .camera import VIEWS, Camera, write_png
    from .model import build_model
    from .physics import Simulator

    if args.view not in VIEWS:
        print(f"kagami sim render: unknown view {args.view!r}; views: {', '.join(VIEWS)}", file=sys.stderr)
        return 2
    sim = build_model(_profile(args.profile), scene=args.scene)
    s = Simulator(sim)
    s.set_targets(sim.reference, np.zeros(len(sim.joints)))
    s.advance(int(args.settle / s.dt))
    try:
        cam = Camera(sim, width, height)
    except Exception as exc:  # noqa: BLE001 - no GL backend: say so
        print(f"kagami sim render: cannot render offscreen ({exc}); set MUJOCO_GL=egl or osmesa", file=sys.stderr)
        return 1
    try:
        frame = cam.render(s.data, args.view)
    finally:
        cam.close()
    args.out.mkdir(parents=True, exist_ok=True)
    rgb_path, depth_path = args.out / f"{args.view}_rgb.png", args.out / f"{args.view}_depth.npy"
    write_png(rgb_path, frame.rgb)
    np.save(depth_path, frame.depth)
    print(f"wrote {rgb_path} and {depth_path} (depth {frame.depth.min():.2f}..{frame.depth.max():.2f} m)")
    return 0


COMMANDS = {"info": info_main, "push": push_main, "render": render_main}


def main(argv: Sequence[str] | None = None) -> int:
    argv = list(sys.argv[1:] if argv is None else argv)
    if not argv or argv[0] in ("-h", "--help"):
        print(__doc__.strip())
        print(f"\nusage: kagami sim {{{','.join(COMMANDS)}}} [options]  (kagami sim COMMAND --help)")
        return 0 if argv else 2
    if argv[0] not in COMMANDS:
        print(f"kagami sim: unknown command {argv[0]!r}; commands: {', '.join(COMMANDS)}", file=sys.stderr)
        return 2
    try:
        return COMMANDS[argv[0]](argv[1:])
    except SystemExit as exc:
        if isinstance(exc.code, str):
            print(exc.code, file=sys.stderr)
            return 2
        return int(exc.code or 0)


if __name__ == "__main__":
    sys.exit(main())
