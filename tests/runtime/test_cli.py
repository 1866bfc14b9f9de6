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


def test_echo_prints_decoded_messages(bus: TestBus) -> None:
    proc = subprocess.Popen([*KAGAMI, "echo", "human/head", "--count", "2", "--timeout", "60", *bus.client_args()],
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    pub = bus.publisher("human/head", HeadPose)
    stop = threading.Event()

    def feed() -> None:
        while not stop.is_set():
            bus.put_raw("human/head", b"garbage")
            pub.put(HeadPose(header=pub.header(), pan=0.25, tilt=-0.1))
            time.sleep(0.1)

    threading.Thread(target=feed, daemon=True).start()
    try:
        out, err = proc.communicate(timeout=60)
    finally:
        stop.set()
        proc.kill()
    assert proc.returncode == 0, err
    lines = [json.loads(line) for line in out.splitlines()]
    assert len(lines) == 2
    assert lines[0]["type"] == "HeadPose" and lines[0]["message"]["pan"] == 0.25
    assert "invalid" in err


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
