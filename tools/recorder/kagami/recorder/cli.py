"""``kagami record OUT.rrd`` and ``kagami replay IN.rrd``: the Zenoh side of the recorder."""

from __future__ import annotations

import queue
import sys
import threading
import time
from collections import Counter
from collections.abc import Sequence
from pathlib import Path

import msgspec
import rerun as rr
import zenoh

from kagami.protocol import TOPICS, DecodeError, decode, topic_for_key

from kagami.runtime import install_signal_handlers, tool_node, tool_parser
from .rrd import read_raw
from .scene import REPLAYABLE, logs_for, raw_entity


class Writer:
    """Logs decoded messages into a rerun recording from one thread (Zenoh callbacks only enqueue)."""

    def __init__(self, rec: rr.RecordingStream, poser: object | None, pose_hz: float) -> None:
        self.rec = rec
        self.poser = poser
        self.pose_period_ns = int(1e9 / pose_hz) if pose_hz > 0 else 0
        self._last_pose = 0
        self.q: queue.Queue = queue.Queue(maxsize=100_000)
        self.counts: Counter[str] = Counter()
        self.errors = 0
        self.dropped = 0
        self._mode: str | None = None
        if poser is not None:
            for entity, arch in poser.static_logs():  # type: ignore[attr-defined]
                rec.log(entity, arch, static=True)

    def offer(self, suffix: str, payload: bytes) -> None:
        try:
            self.q.put_nowait((suffix, payload))
        except queue.Full:
            self.dropped += 1

    def run(self, stop: threading.Event) -> None:
        while not (stop.is_set() and self.q.empty()):
            try:
                suffix, payload = self.q.get(timeout=0.1)
            except queue.Empty:
                continue
            self.write(suffix, payload)

    def write(self, suffix: str, payload: bytes) -> None:
        topic = topic_for_key(f"kagami/x/{suffix}")
        try:
            msg = decode(payload, topic.message, key=suffix)
        except DecodeError as exc:
            self.errors += 1
            print(f"kagami record: {exc}", file=sys.stderr)
            return
        self.counts[suffix] += 1
        self.rec.set_time("time", timestamp=msg.header.wall_ns * 1e-9)
        if suffix in REPLAYABLE:
            self.rec.log(raw_entity(suffix), rr.TextDocument(payload.decode(), media_type="application/json"))
        for entity, arch in logs_for(suffix, msg, self._mode):
            self.rec.log(entity, arch)
        if suffix == "servo/status":
            self._mode = msg.mode  # type: ignore[attr-defined]
        if suffix == "robot/state" and self.poser is not None:
            if msg.header.wall_ns - self._last_pose >= self.pose_period_ns:
                self._last_pose = msg.header.wall_ns
                for entity, arch in self.poser.pose_logs(msg):  # type: ignore[attr-defined]
                    self.rec.log(entity, arch)


def record_main(argv: Sequence[str]) -> int:
    parser = tool_parser("record", "Subscribe to every Kagami stream and "
                                     "write a rerun recording (.rrd): the robot posed over time, the human "
                                     "keypoints, references, modes and plots. Open it with `rerun OUT.rrd`.")
    parser.add_argument("out", type=Path, help="output .rrd file")
    parser.add_argument("--duration", type=float, default=0.0, help="stop after this many seconds (0: on Ctrl-C)")
    parser.add_argument("--pose-hz", type=float, default=30.0, help="rate at which the robot meshes are posed")
    parser.add_argument("--profile", default="", help="robot profile of the model to pose (default: --robot)")
    parser.add_argument("--no-robot", action="store_true", help="do not log the robot model")
    args = parser.parse_args(list(argv))
    if args.out.suffix != ".rrd":
        print("kagami record: the output file must end in .rrd", file=sys.stderr)
        return 2
    node = tool_node(args, "recorder", announce=True, principal="recorder")
    poser = None
    if not args.no_robot:
        from kagami.robot import ProfileError, build_model, load_profile

        from .robot import RecordedRobot
        try:
            poser = RecordedRobot(build_model(load_profile(args.profile or node.robot)))
        except (ProfileError, OSError) as exc:
            print(f"kagami record: robot model not logged ({exc}); use --no-robot to silence", file=sys.stderr)
    rec = rr.RecordingStream("kagami", recording_id=f"kagami-{node.robot}-{time.time_ns()}")
    rec.save(str(args.out))
    writer = Writer(rec, poser, args.pose_hz)
    stop = threading.Event()
    install_signal_handlers(stop)
    prefix = f"kagami/{node.robot}/"

    def on_sample(sample: zenoh.Sample) -> None:
        if sample.kind == zenoh.SampleKind.PUT:
            writer.offer(str(sample.key_expr).removeprefix(prefix), sample.payload.to_bytes())

    subs = [node.session.declare_subscriber(prefix + t.suffix, on_sample) for t in TOPICS]
    thread = threading.Thread(target=writer.run, args=(stop,), daemon=True)
    thread.start()
    node.go_live()
    print(f"kagami record: recording kagami/{node.robot}/** to {args.out} "
          f"({'for %.0f s' % args.duration if args.duration else 'Ctrl-C to stop'})", file=sys.stderr)
    try:
        deadline = time.monotonic() + args.duration if args.duration else None
        while not stop.wait(0.25):  # timed: signals are handled when the main thread wakes
            if deadline is not None and time.monotonic() >= deadline:
                break
    finally:
        stop.set()
        for s in subs:
            s.undeclare()
        thread.join(30)
        rec.flush()
        rec.disconnect()
        node.close()
    total = sum(writer.counts.values())
    summary = ", ".join(f"{k} {n}" for k, n in sorted(writer.counts.items()))
    print(f"kagami record: wrote {total} messages to {args.out} ({summary or 'none'}); "
          f"{writer.errors} invalid, {writer.dropped} dropped", file=sys.stderr)
    return 0


def replay_main(argv: Sequence[str]) -> int:
    parser = tool_parser("replay", "Feed the human streams of a recording "
                                     "(keypoints, head pose, utterances) back into the stack with their "
                                     "original timing, re-stamped as new messages.")
    parser.add_argument("recording", type=Path, help=".rrd file written by kagami record")
    parser.add_argument("--speed", type=float, default=1.0, help="playback speed factor")
    parser.add_argument("--only", default=",".join(REPLAYABLE), help="comma-separated keys to replay")
    parser.add_argument("--loop", action="store_true", help="play again and again until Ctrl-C")
    args = parser.parse_args(list(argv))
    if not args.recording.exists():
        print(f"kagami replay: {args.recording} does not exist", file=sys.stderr)
        return 2
    only = [k for k in args.only.split(",") if k]
    bad = [k for k in only if k not in REPLAYABLE]
    if bad or args.speed <= 0:
        print(f"kagami replay: can replay {', '.join(REPLAYABLE)} at a positive speed", file=sys.stderr)
        return 2
    try:
        events = [e for e in read_raw(args.recording) if e[1] in only]
    except (OSError, ValueError) as exc:
        print(f"kagami replay: cannot read {args.recording}: {exc}", file=sys.stderr)
        return 2
    if not events:
        print(f"kagami replay: {args.recording} holds no {', '.join(only)} messages", file=sys.stderr)
        return 1
    node = tool_node(args, "replay", announce=True, principal="recorder")
    stop = threading.Event()
    install_signal_handlers(stop)
    pubs = {k: node.publisher(k, topic_for_key(f"kagami/x/{k}").message) for k in only}
    node.go_live()
    try:
        for pub in pubs.values():
            pub.wait_matched(3.0)
        sent = 0
        while not stop.is_set():
            t0_rec = events[0][0]
            t0 = time.monotonic_ns()
            for t_ns, suffix, payload in events:
                due = t0 + int((t_ns - t0_rec) / args.speed)
                delay = (due - time.monotonic_ns()) / 1e9
                if delay > 0 and stop.wait(delay):
                    break
                pub = pubs[suffix]
                msg = decode(payload, pub.message_type, key=suffix)
                pub.put(msgspec.structs.replace(msg, header=pub.header()))
                sent += 1
            if not args.loop:
                break
        print(f"kagami replay: published {sent} messages", file=sys.stderr)
    finally:
        node.close()
    return 0
