"""The kagami command line as real processes against a real Zenoh bus."""

from __future__ import annotations

import json
import subprocess
import sys
import threading
import time

from kagami.protocol import HeadPose, Utterance
from support.harness import TestBus

KAGAMI = [sys.executable, "-m", "kagami.cli"]


def run(*args: str, timeout: float = 60) -> subprocess.CompletedProcess:
    return subprocess.run([*KAGAMI, *args], capture_output=True, text=True, timeout=timeout)


def test_help_lists_commands() -> None:
    out = run("--help")
    assert out.returncode == 0
    for cmd in ("up", "echo", "say", "status", "schema"):
        assert cmd in out.stdout
    bad = run("frobnicate")
    assert bad.returncode == 2 and "unknown command" in bad.stderr


def test_schema_and_keys() -> None:
    out = run("schema", "JointState")
    assert out.returncode == 0 and json.loads(out.stdout)["$id"] == "kagami.JointState/2"
    assert run("schema", "Nope").returncode == 2
    keys = run("keys", "--robot", "g1")
    assert "kagami/g1/robot/state" in keys.stdout


def _echo(bus: TestBus, key: str, feed_once, count: int = 2) -> tuple[list[dict], str]:
    """Run ``kagami echo KEY --count N`` while ``feed_once()`` publishes every 0.1 s; its JSON lines
    and its stderr."""
    proc = subprocess.Popen([*KAGAMI, "echo", key, "--count", str(count), "--timeout", "60", *bus.client_args()],
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    stop = threading.Event()

    def feed() -> None:
        while not stop.is_set():
            feed_once()
            time.sleep(0.1)

    threading.Thread(target=feed, daemon=True).start()
    try:
        out, err = proc.communicate(timeout=60)
    finally:
        stop.set()
        proc.kill()
    assert proc.returncode == 0, err
    return [json.loads(line) for line in out.splitlines()], err


def test_echo_prints_decoded_messages(bus: TestBus) -> None:
    pub = bus.publisher("human/head", HeadPose)

    def feed() -> None:
        bus.put_raw("human/head", b"garbage")
        pub.put(HeadPose(header=pub.header(), pan=0.25, tilt=-0.1))

    lines, err = _echo(bus, "human/head", feed)
    assert len(lines) == 2
    assert lines[0]["type"] == "HeadPose" and lines[0]["message"]["pan"] == 0.25
    assert "invalid" in err


def test_echo_summarizes_depth_images(bus: TestBus) -> None:
    import numpy as np

    from kagami.protocol import DepthImage, encode, encoding_string
    pub = bus.publisher("sensor/depth", DepthImage)
    depth = np.full((240, 320), 2500, np.uint16)
    depth[:10] = 0

    def feed() -> None:
        frame = DepthImage.from_array(pub.header(), depth, fx=290.0, fy=290.0, cx=159.5, cy=119.5)
        bus.put_raw("sensor/depth", encode(frame)[:-1], encoding=encoding_string(DepthImage))
        pub.put(frame)

    lines, err = _echo(bus, "sensor/depth", feed)
    assert len(lines) == 2 and lines[0]["type"] == "DepthImage"
    message = lines[0]["message"]
    assert (message["width"], message["height"], message["encoding"]) == (320, 240, "16UC1")
    assert message["data"] == {"bytes": 153600, "pixels": 76800, "no_return": 3200, "min_m": 2.5, "max_m": 2.5}
    assert "truncated" in err


def test_say_without_speech_service_fails_clearly(bus: TestBus) -> None:
    out = run("say", "open left hand", "--wait", "1", *bus.client_args())
    assert out.returncode == 1 and "no speech service" in out.stderr


def test_say_publishes_utterance(bus: TestBus) -> None:
    got = bus.collect("speech/utterance", Utterance)
    out = run("say", "close", "both", "hands", "--wait", "2", *bus.client_args())
    msg = got.wait_for(timeout=10)
    assert msg.text == "close both hands"
    assert out.returncode == 1 and "no parse came back" in out.stderr  # nothing answers on this bus


def test_status_lists_alive_tokens(bus: TestBus) -> None:
    out = run("status", "--json", "--wait", "1.5", *bus.client_args())
    assert out.returncode == 0, out.stderr
    status = json.loads(out.stdout)
    assert status[bus.node.service_id]["alive"] is True


def test_up_rejects_unknown_service() -> None:
    out = run("up", "--only", "nosuch")
    assert out.returncode == 2 and "unknown service" in out.stderr
