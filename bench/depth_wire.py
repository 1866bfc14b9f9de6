"""Depth frames on the bus: a 320x240 uint16 ``DepthImage``'s publish -> receive time between two
processes over loopback, with Zenoh shared memory (the default) and without it, plus the codec's
encode/decode cost.

This process publishes through a runtime ``Node`` (``node.publisher("sensor/depth", DepthImage)``,
exactly as a camera service does); a second process (this script with ``--receive``) subscribes
through its own ``Node`` (``node.subscribe``: decode and validation included) and records, for every
frame, its monotonic clock minus the frame header's ``stamp_ns``, taken just before the frame is
built, encoded and put: so the time covers build + encode + Zenoh + decode, what a detector sees.
Both processes share the host, so their monotonic clocks compare. The receiver also counts how many
samples arrived in shared memory (``ZBytes.as_shm()``), which tells whether SHM was really used.

Variants: ``shm``: Zenoh's defaults (shared memory on, payloads >= 3 KiB moved into it
implicitly); ``noshm``: ``transport/shared_memory/enabled: false`` on both sides. They alternate
over ``--rounds`` rounds (each a fresh receiver process), so a change of load on the machine hits
both alike; a 640x480 frame (614 KB) gets one round each, to show the trend with size. The codec
costs (encode, decode with validation, for 16UC1 and for 32FC1 with NaN pixels, whose decode
checks every pixel) are medians of in-process calls, beside the same frame as a JSON list.

    .venv/bin/python bench/depth_wire.py [--frames 300] [--rounds 2] [--rate-hz 100]

Last line: ``BENCH depth-wire e2e_us_p50=... e2e_us_p99=... e2e_noshm_us_p50=... e2e_noshm_us_p99=...
e2e640_us_p50=... e2e640_noshm_us_p50=... encode_us_p50=... decode_us_p50=... decode32_us_p50=...
bytes=... shm=...`` (``e2e_*``: 320x240 with the defaults; ``shm``: the fraction of those samples
that arrived in shared memory).
"""

from __future__ import annotations

import argparse
import json
import socket
import subprocess
import sys
import tempfile
import threading
import time
from pathlib import Path

import msgspec
import numpy as np
import zenoh

from kagami.protocol import DepthImage, Header, decode, encode, encoding_string
from kagami.runtime import CommonConfig, Node, ZenohConfig

ROBOT = "bench"
WIDTH, HEIGHT = 320, 240
INTRINSICS = {"fx": 290.0, "fy": 290.0, "cx": 159.5, "cy": 119.5}
NO_SHM = "{transport: {shared_memory: {enabled: false}}}\n"


def free_port() -> int:
    with socket.socket(socket.AF_INET, socket.SOCK_STREAM) as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def node(name: str, *, listen: tuple[str, ...] = (), connect: tuple[str, ...] = (), config: str = "") -> Node:
    return Node(name, CommonConfig(robot=ROBOT, zenoh=ZenohConfig(listen=listen, connect=connect, lease_ms=2000,
                                                                  zenoh_config=config)), announce=False)


def frame_mm(seq: int, height: int = HEIGHT, width: int = WIDTH) -> np.ndarray:
    """A person-sized blob 2.5 m away in front of a wall at 4 m, with dropouts; moves with ``seq``."""
    v, u = np.mgrid[0:height, 0:width] * (HEIGHT / height)
    depth = np.full((height, width), 4000, np.uint16)
    body = ((u - 160 - (seq % 40)) / 45.0) ** 2 + ((v - 130) / 100.0) ** 2 < 1.0
    depth[body] = 2500
    depth[::13, ::7] = 0
    return depth


# ------------------------------------------------------------------ receiver process
def receive(args: argparse.Namespace) -> int:
    latencies: list[int] = []
    shm = [0, 0]  # in shared memory, total
    last = [time.monotonic()]
    done = threading.Event()
    n = node("depth-rx", listen=(args.receive,), config=args.config)

    def on_frame(msg: DepthImage) -> None:
        last[0] = time.monotonic()
        if msg.header.seq >= args.warmup and not done.is_set():
            latencies.append(time.monotonic_ns() - msg.header.stamp_ns)
            if len(latencies) >= args.frames:
                done.set()

    def on_sample(sample: zenoh.Sample) -> None:
        shm[0] += sample.payload.as_shm() is not None
        shm[1] += 1

    n.subscribe("sensor/depth", DepthImage, on_frame)
    probe = n.session.declare_subscriber(f"kagami/{ROBOT}/sensor/depth", on_sample)
    deadline = time.monotonic() + args.timeout
    while not done.wait(0.2) and time.monotonic() < deadline:
        if latencies and time.monotonic() - last[0] > 2.0:
            break  # the publisher is done (some frames were dropped)
    probe.undeclare()
    errors = n.metrics.get("decode_errors")
    n.close()
    print(json.dumps({"latency_ns": latencies, "shm": shm[0], "samples": shm[1], "decode_errors": errors}))
    return 0


# ------------------------------------------------------------------ publisher side
def run_once(config: str, shape: tuple[int, int], frames: int, args: argparse.Namespace) -> dict:
    """One receiver process, ``frames`` measured frames of ``shape``: latencies (µs) and SHM counts."""
    endpoint = f"tcp/127.0.0.1:{free_port()}"
    rx = subprocess.Popen([sys.executable, __file__, "--receive", endpoint, "--config", config,
                           "--frames", str(frames), "--warmup", str(args.warmup), "--timeout", "40"],
                          stdout=subprocess.PIPE, text=True)
    tx = node("depth-tx", connect=(endpoint,), config=config)
    try:
        pub = tx.publisher("sensor/depth", DepthImage)
        if not pub.wait_matched(15):
            raise RuntimeError("the receiver never subscribed")
        time.sleep(0.3)  # let the subscriber's second (probe) declaration arrive too
        images = [frame_mm(i, *shape) for i in range(40)]
        period = 1.0 / args.rate_hz
        next_t = time.monotonic()
        for i in range(args.warmup + frames + 20):  # a few spare frames in case one is dropped
            if rx.poll() is not None:
                break
            # the header is stamped now (monotonic): the measured time includes building and encoding
            pub.put(DepthImage.from_array(pub.header(), images[i % len(images)], **INTRINSICS))
            next_t += period
            time.sleep(max(0.0, next_t - time.monotonic()))
        out, _ = rx.communicate(timeout=45)
    finally:
        if rx.poll() is None:
            rx.kill()
        tx.close()
    result = json.loads(out.strip().splitlines()[-1])
    result["latency_us"] = [ns / 1e3 for ns in result.pop("latency_ns")]
    return result


def measure(configs: dict[str, str], shape: tuple[int, int], frames: int, rounds: int,
            args: argparse.Namespace) -> dict[str, dict]:
    """Each variant ``rounds`` times, alternating (so a load change on the machine hits both alike)."""
    runs: dict[str, list[dict]] = {label: [] for label in configs}
    for _ in range(rounds):
        for label, config in configs.items():
            runs[label].append(run_once(config, shape, frames, args))
    out = {}
    for label, results in runs.items():
        lat = np.asarray([v for r in results for v in r["latency_us"]])
        shm, samples = sum(r["shm"] for r in results), sum(r["samples"] for r in results)
        errors = sum(r["decode_errors"] for r in results)
        p50, p99 = np.percentile(lat, [50, 99]) if lat.size else (float("nan"), float("nan"))
        print(f"  {label:<6} {shape[1]}x{shape[0]}  n={lat.size:<5} p50 {p50:7.0f} us  p99 {p99:7.0f} us  "
              f"max {lat.max() if lat.size else 0:7.0f} us  in shared memory {shm}/{samples}  decode errors {errors}")
        out[label] = {"p50": p50, "p99": p99, "shm": shm / max(1, samples), "n": int(lat.size)}
    return out


def time_us(fn, repeat: int) -> float:
    """Median wall time of ``fn()``, µs."""
    times = []
    for _ in range(repeat):
        t0 = time.perf_counter_ns()
        fn()
        times.append(time.perf_counter_ns() - t0)
    return float(np.median(times)) / 1e3


def codec_costs() -> dict:
    header = Header(source="bench", seq=0, stamp_ns=1, wall_ns=1)
    depth_mm = frame_mm(0)
    mm = DepthImage.from_array(header, depth_mm, **INTRINSICS)
    depth_m = (depth_mm / 1000.0).astype(np.float32)
    depth_m[depth_m == 0] = np.nan
    m = DepthImage.from_array(header, depth_m, **INTRINSICS)
    data, data32 = encode(mm), encode(m)
    enc = encoding_string(DepthImage)
    as_list = msgspec.json.encode(depth_mm.tolist())
    costs = {
        "bytes": len(data), "bytes32": len(data32),
        "encode_us": time_us(lambda: encode(mm), 300),
        "decode_us": time_us(lambda: decode(data, DepthImage, encoding=enc), 300),
        "encode32_us": time_us(lambda: encode(m), 100),
        "decode32_us": time_us(lambda: decode(data32, DepthImage, encoding=enc), 100),
        "from_array_us": time_us(lambda: DepthImage.from_array(header, depth_mm, **INTRINSICS), 300),
        "json_list_bytes": len(as_list),
        "json_list_encode_us": time_us(lambda: msgspec.json.encode(depth_mm.tolist()), 10),
        "json_list_decode_us": time_us(lambda: msgspec.json.decode(as_list), 10),
    }
    print(f"codec, 320x240: 16UC1 {costs['bytes']} B, encode {costs['encode_us']:.0f} us, decode "
          f"{costs['decode_us']:.0f} us, from_array {costs['from_array_us']:.0f} us; "
          f"32FC1 {costs['bytes32']} B, encode {costs['encode32_us']:.0f} us, decode with the pixel check "
          f"{costs['decode32_us']:.0f} us")
    print(f"for comparison, the same uint16 frame as a JSON list of lists: {costs['json_list_bytes']} B, encode "
          f"{costs['json_list_encode_us']:.0f} us, decode {costs['json_list_decode_us']:.0f} us (numpy tolist included)")
    return costs


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--frames", type=int, default=300, help="measured 320x240 frames per variant and round")
    parser.add_argument("--rounds", type=int, default=2, help="rounds, alternating the variants")
    parser.add_argument("--warmup", type=int, default=60, help="frames sent before measuring")
    parser.add_argument("--rate-hz", type=float, default=100.0, help="publication rate")
    parser.add_argument("--receive", default="", help=argparse.SUPPRESS)
    parser.add_argument("--config", default="", help=argparse.SUPPRESS)
    parser.add_argument("--timeout", type=float, default=40.0, help=argparse.SUPPRESS)
    args = parser.parse_args()
    if args.receive:
        return receive(args)
    t0 = time.monotonic()
    costs = codec_costs()
    with tempfile.TemporaryDirectory() as tmp:
        no_shm = Path(tmp) / "no_shm.json5"
        no_shm.write_text(NO_SHM)
        configs = {"shm": "", "noshm": str(no_shm)}
        print(f"publish -> receive, 16UC1 at {args.rate_hz:.0f} Hz, two processes over tcp loopback "
              f"({args.rounds} alternating rounds per variant):")
        small = measure(configs, (HEIGHT, WIDTH), args.frames, args.rounds, args)
        print("  and a 640x480 frame (614 KB), one round each:")
        large = measure(configs, (2 * HEIGHT, 2 * WIDTH), args.frames // 2, 1, args)
    shm, plain = small["shm"], small["noshm"]
    for name, r in (("320x240", small), ("640x480", large)):
        print(f"shared memory, {name}: {r['shm']['shm'] * 100:.0f} % of samples arrived in it with the defaults; "
              f"without / with: p50 {r['noshm']['p50'] / r['shm']['p50']:.2f}, p99 {r['noshm']['p99'] / r['shm']['p99']:.2f}")
    print(f"(in {time.monotonic() - t0:.0f} s)")
    print(f"BENCH depth-wire e2e_us_p50={shm['p50']:.0f} e2e_us_p99={shm['p99']:.0f} "
          f"e2e_noshm_us_p50={plain['p50']:.0f} e2e_noshm_us_p99={plain['p99']:.0f} "
          f"e2e640_us_p50={large['shm']['p50']:.0f} e2e640_noshm_us_p50={large['noshm']['p50']:.0f} "
          f"encode_us_p50={costs['encode_us']:.0f} decode_us_p50={costs['decode_us']:.0f} "
          f"decode32_us_p50={costs['decode32_us']:.0f} bytes={costs['bytes']} shm={shm['shm']:.2f}")
    return 0 if shm["n"] and plain["n"] else 1


if __name__ == "__main__":
    sys.exit(main())
