"""``kagami echo | say | status | schema | keys``: talk to a running stack from a terminal."""

from __future__ import annotations

import argparse
import json
import sys
import threading
import time
from collections.abc import Sequence

import zenoh

from kagami.protocol import (DecodeError, ServiceHealth, SpeechCommand, Utterance, alive_prefix, decode,
                             decode_any, resolve, topic_for_key)
from kagami.protocol import keys as keymod
from kagami.protocol import schema as schemamod
from kagami.protocol.codec import parse_encoding, to_builtins

from kagami.runtime.node import Node
from kagami.runtime.tool import tool_node, tool_parser


# ------------------------------------------------------------------ echo
def echo_main(argv: Sequence[str]) -> int:
    parser = tool_parser("echo", "Print every message on KEY as one JSON object per line (stdout); invalid "
                     "payloads are reported on stderr and counted. A message with a blob (a depth image "
                     "on sensor/depth) prints its metadata and a summary of the blob, never the bytes.")
    parser.add_argument("key", help="key suffix (human/keypoints), full key (kagami/talos/robot/state) or wildcard")
    parser.add_argument("-n", "--count", type=int, default=0, help="exit after N messages (0: until Ctrl-C)")
    parser.add_argument("--timeout", type=float, default=0.0, help="exit after this many seconds (0: never)")
    args = parser.parse_args(list(argv))
    node = tool_node(args, "echo")
    full = resolve(node.robot, args.key)
    done = threading.Event()
    received = [0, 0]  # good, bad
    lock = threading.Lock()

    def on_sample(sample: zenoh.Sample) -> None:
        if sample.kind != zenoh.SampleKind.PUT or done.is_set():
            return
        k = str(sample.key_expr)
        payload = sample.payload.to_bytes()
        encoding = str(sample.encoding)
        try:
            if parse_encoding(encoding):
                msg = decode_any(payload, encoding, key=k)
            else:
                msg = decode(payload, topic_for_key(k).message, key=k)
        except (DecodeError, KeyError) as exc:
            with lock:
                received[1] += 1
            print(f"kagami echo: {exc}", file=sys.stderr, flush=True)
            return
        line = json.dumps({"key": k, "type": type(msg).__name__, "message": to_builtins(msg)})
        with lock:
            if done.is_set():
                return
            print(line, flush=True)
            received[0] += 1
            if args.count and received[0] >= args.count:
                done.set()

    from kagami.runtime.shutdown import install_signal_handlers
    install_signal_handlers(done)
    sub = node.session.declare_subscriber(full, on_sample)
    deadline = time.monotonic() + args.timeout if args.timeout else None
    try:
        while not done.wait(0.25):  # timed: signals are handled when the main thread wakes
            if deadline is not None and time.monotonic() >= deadline:
                break
    finally:
        sub.undeclare()
        node.close()
    if received[1]:
        print(f"kagami echo: {received[1]} invalid payload(s)", file=sys.stderr)
    return 0 if (args.count == 0 or received[0] >= args.count) else 1


# ------------------------------------------------------------------ say
def say_main(argv: Sequence[str]) -> int:
    parser = tool_parser("say", "Publish TEXT as an Utterance (as if the operator said it) and print the speech "
                     "service's parse or rejection.")
    parser.add_argument("text", nargs="+", help="what the operator says, e.g. move right hand forward 5 cm")
    parser.add_argument("--operator", default="operator", help="operator name in the utterance")
    parser.add_argument("--wait", type=float, default=3.0, help="seconds to wait for a listener and for the parse")
    args = parser.parse_args(list(argv))
    text = " ".join(args.text)
    node = tool_node(args, "say")
    replies: list[SpeechCommand] = []
    got = threading.Event()
    try:
        pub = node.publisher("speech/utterance", Utterance)
        node.subscribe("speech/command", SpeechCommand, lambda m: (replies.append(m), got.set()))
        if not pub.wait_matched(args.wait):
            print(f"kagami say: no speech service is listening on {pub.key} "
                  f"(is the stack running? try `kagami status`)", file=sys.stderr)
            return 1
        time.sleep(0.2)  # let the reply subscription reach the speech service too
        header = pub.header()
        pub.put(Utterance(header=header, text=text, operator=args.operator))
        deadline = time.monotonic() + args.wait
        while time.monotonic() < deadline:
            for reply in replies:
                origin = reply.header.origin
                if origin is not None and origin.source == header.source and origin.seq == header.seq:
                    print(json.dumps(to_builtins(reply)))
                    return 0 if reply.command.__class__.__name__ != "RejectionSpec" else 4
            got.wait(0.05)
            got.clear()
        print("kagami say: published, but no parse came back from the speech service", file=sys.stderr)
        return 1
    finally:
        node.close()


# ------------------------------------------------------------------ status
def collect_status(node: Node, wait_s: float) -> dict[str, dict]:
    """Alive services (liveliness) and their latest ServiceHealth, gathered for ``wait_s`` seconds."""
    alive: set[str] = set()
    for reply in node.session.liveliness().get(alive_prefix(node.robot), timeout=wait_s):
        if reply.ok is not None:
            alive.add(str(reply.ok.key_expr).rsplit("/", 1)[-1])
    health: dict[str, ServiceHealth] = {}
    node.subscribe("health/*", ServiceHealth, lambda h: health.__setitem__(h.service, h))
    time.sleep(wait_s)
    out: dict[str, dict] = {}
    for name in sorted(alive | set(health)):
        h = health.get(name)
        errors = sum(v for k, v in (h.counters.items() if h else []) if ":" not in k and "error" in k)
        out[name] = {"alive": name in alive, "state": h.state if h else "unknown",
                     "uptime_s": round(h.uptime_s, 1) if h else None,
                     "rates_in": {k: round(v, 1) for k, v in h.rates_in.items()} if h else {},
                     "rates_out": {k: round(v, 1) for k, v in h.rates_out.items()} if h else {},
                     "errors": errors, "deadline_misses": h.counters.get("deadline_misses", 0) if h else 0,
                     "message": h.message if h else ""}
    return out


def status_main(argv: Sequence[str]) -> int:
    parser = tool_parser("status", "List the services alive on the network (liveliness tokens) with their "
                     "message rates and error counts (ServiceHealth).")
    parser.add_argument("--wait", type=float, default=2.5, help="seconds to listen for health messages")
    parser.add_argument("--json", action="store_true", help="print JSON instead of a table")
    args = parser.parse_args(list(argv))
    node = tool_node(args, "status")
    try:
        status = collect_status(node, args.wait)
    finally:
        node.close()
    if args.json:
        print(json.dumps(status, indent=2))
        return 0 if status else 1
    if not status:
        print(f"no Kagami service is alive for robot {node.robot!r}")
        return 1
    print(f"{'service':<12} {'alive':<6} {'state':<9} {'errors':>6} {'misses':>6}  rates out (Hz)")
    for name, s in status.items():
        rates = ", ".join(f"{k} {v}" for k, v in s["rates_out"].items()) or "-"
        print(f"{name:<12} {'yes' if s['alive'] else 'NO':<6} {s['state']:<9} {s['errors']:>6} "
              f"{s['deadline_misses']:>6}  {rates}")
    return 0


# ------------------------------------------------------------------ schema / keys
def schema_main(argv: Sequence[str]) -> int:
    parser = argparse.ArgumentParser(prog="kagami schema", description="Print the JSON Schema of a message type.")
    parser.add_argument("message", nargs="?", help="message type, e.g. JointState")
    parser.add_argument("--list", action="store_true", help="list message types")
    parser.add_argument("--write", action="store_true", help="regenerate protocol/schemas/*.json")
    args = parser.parse_args(list(argv))
    if args.list or (not args.message and not args.write):
        for name in schemamod.BY_NAME:
            print(name)
        return 0
    if args.write:
        for path in schemamod.write_all():
            print(path.name)
        return 0
    try:
        print(schemamod.render(schemamod.lookup(args.message)), end="")
    except KeyError as exc:
        print(f"kagami schema: {exc.args[0]}", file=sys.stderr)
        return 2
    return 0


def keys_main(argv: Sequence[str]) -> int:
    parser = argparse.ArgumentParser(prog="kagami keys", description="List every Kagami key expression.")
    parser.add_argument("--robot", default=keymod.DEFAULT_ROBOT)
    parser.add_argument("--markdown", action="store_true", help="the table of protocol/README.md")
    args = parser.parse_args(list(argv))
    if args.markdown:
        print(keymod.markdown_table())
        return 0
    for t in keymod.TOPICS:
        print(f"{resolve(args.robot, t.suffix):<40} {t.message.__name__:<16} {t.rate}")
    return 0
