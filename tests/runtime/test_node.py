"""Node over a real Zenoh session on loopback: typed pub/sub, bad input counted, liveliness."""

from __future__ import annotations

import time

import pytest

from kagami.protocol import HeadPose, JointState, ServiceHealth
from kagami.protocol.examples import example
from kagami.runtime import CommonConfig, Node, ZenohConfig
from support.harness import TestBus


@pytest.fixture
def node(bus: TestBus):
    n = Node("perception", CommonConfig(robot=bus.robot, health_hz=5.0, zenoh=ZenohConfig(
        connect=(bus.endpoint,), listen=("tcp/127.0.0.1:0",), lease_ms=2000)))
    yield n
    n.close()


def _wait(pred, timeout=10.0):
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        if pred():
            return True
        time.sleep(0.02)
    return False


def test_typed_pub_sub_and_header(bus: TestBus, node: Node) -> None:
    got = bus.collect("human/head", HeadPose)
    pub = node.publisher("human/head", HeadPose)
    assert pub.wait_matched(10)
    for i in range(3):
        pub.put(HeadPose(header=pub.header(), pan=0.1 * i, tilt=0.0))
    msgs = got.wait_count(3)
    assert [m.header.seq for m in msgs] == [0, 1, 2]
    assert all(m.header.source == "perception" for m in msgs)
    with pytest.raises(TypeError):
        pub.put(example(JointState))  # wrong type for the key


def test_bad_input_is_counted_not_fatal(bus: TestBus, node: Node) -> None:
    good: list[HeadPose] = []
    node.subscribe("human/head", HeadPose, good.append)
    boom: list[int] = []

    def exploding(msg: JointState) -> None:
        boom.append(1)
        raise RuntimeError("handler bug")

    node.subscribe("robot/state", JointState, exploding)
    pub = bus.publisher("human/head", HeadPose)
    assert pub.wait_matched(10)
    bus.put_raw("human/head", b"{not json")
    bus.put_raw("human/head", b'{"header": {"source": "x", "seq": 0, "stamp_ns": 1, "wall_ns": 1}, "pan": 1e999, "tilt": 0}')
    bus.put_raw("human/head", b'{"header": {"source": "x", "seq": 0, "stamp_ns": 1, "wall_ns": 1}, "pan": "left", "tilt": 0}')
    pub.put(HeadPose(header=pub.header(), pan=0.2, tilt=0.1))
    st = bus.publisher("robot/state", JointState)
    assert st.wait_matched(10)
    st.put(example(JointState))
    assert _wait(lambda: len(good) == 1 and node.metrics.get("decode_errors") == 3 and boom)
    assert node.metrics.get("decode_errors:human/head") == 3
    assert _wait(lambda: node.metrics.get("handler_errors") == 1)


def test_health_reports_rates_and_counters(bus: TestBus, node: Node) -> None:
    health = bus.collect(f"health/{node.service_id}", ServiceHealth)
    node.add_counters(lambda: {"frames_held": 4})
    import threading
    threading.Thread(target=node.run, daemon=True).start()
    h = health.wait_for(lambda m: m.state == "ok", timeout=10)
    assert h.service == "perception" and h.counters["frames_held"] == 4
    bus.wait_alive("perception", True, 10)
    node.close()
    bus.wait_alive("perception", False, 10)


def test_commands_are_never_dropped_streams_are(node: Node) -> None:
    """Delivery policy of the protocol's key table: an e-stop, an utterance, a gripper command or a
    push blocks on a congested link (and goes first); a 200 Hz stream drops instead of stalling."""
    import zenoh

    from kagami.protocol import TOPICS, HandCommand, JointCommand, ServoCommand, TaskFrame
    commands = {t.suffix for t in TOPICS if t.delivery == "command"}
    assert {"servo/command", "speech/utterance", "hands/command", "robot/hands", "sim/wrench"} <= commands
    assert all(t.rate in ("on demand", "per utterance") for t in TOPICS if t.delivery == "command")
    for suffix, msg, blocks in (("servo/command", ServoCommand, True), ("hands/command", HandCommand, True),
                                ("robot/command", JointCommand, False), ("sync/frame", TaskFrame, False)):
        pub = node.publisher(suffix, msg)._pub
        want = zenoh.CongestionControl.BLOCK if blocks else zenoh.CongestionControl.DROP
        assert pub.congestion_control == want, suffix
        assert (pub.priority == zenoh.Priority.INTERACTIVE_HIGH) == blocks, suffix


def test_depth_images_travel_binary_and_bad_frames_are_counted(bus: TestBus, node: Node) -> None:
    """A DepthImage through two Nodes over real Zenoh on loopback: the publisher declares the binary
    encoding and puts binary payloads; the subscriber decodes them; malformed frames are counted."""
    import numpy as np

    from kagami.protocol import DepthImage, encode, encoding_string

    got = bus.collect("sensor/depth", DepthImage)
    pub = node.publisher("sensor/depth", DepthImage)
    assert pub.wait_matched(10)
    assert str(pub._pub.encoding) == "application/x-kagami-binary;kagami.DepthImage/1"
    depth = np.arange(320 * 240, dtype=np.uint16).reshape(240, 320)
    intrinsics = {"fx": 290.0, "fy": 290.0, "cx": 159.5, "cy": 119.5}
    good = encode(DepthImage.from_array(pub.header(), depth, **intrinsics))
    enc = encoding_string(DepthImage)
    bus.put_raw("sensor/depth", good[:-7], encoding=enc)                      # truncated
    bus.put_raw("sensor/depth", good.replace(b'"width":320', b'"width":321'), encoding=enc)  # bytes vs dims
    bus.put_raw("sensor/depth", b'{"header": {}}', encoding="application/json;kagami.DepthImage/1")  # as JSON
    pub.put(DepthImage.from_array(pub.header(), depth, **intrinsics))
    msg = got.wait_for(timeout=10)
    np.testing.assert_array_equal(np.asarray(msg.to_array()), depth)
    assert msg.header.source == "perception" and (msg.width, msg.height, msg.encoding) == (320, 240, "16UC1")
    assert _wait(lambda: bus.node.metrics.get("decode_errors:sensor/depth") == 3)
    assert len(got.messages) == 1
