"""kagami record / replay as real processes on a real Zenoh bus, with a real rerun file."""

from __future__ import annotations

import shutil
import subprocess
import sys
import threading
import time
from pathlib import Path

import pytest
from rerun.chunk import RrdReader

from kagami.protocol import AuditEntry, BodyKeypoints, HeadPose, JointState, ServoStatus
from kagami.recorder.rrd import read_raw
from kagami.robot import load_profile
from support.harness import TestBus

KAGAMI = [sys.executable, "-m", "kagami.cli"]
NAMES = ["head", "neck", "right_shoulder", "right_elbow", "right_wrist"]


def _feed(bus: TestBus, stop: threading.Event, sent: list) -> None:
    kp = bus.publisher("human/keypoints", BodyKeypoints)
    head = bus.publisher("human/head", HeadPose)
    state = bus.publisher("robot/state", JointState)
    status = bus.publisher("servo/status", ServoStatus)
    audit = bus.publisher("console/audit", AuditEntry)  # the console's audit trail is kept too
    joints = list(load_profile("talos").active_joints)
    i = 0
    while not stop.is_set():
        pts = [[0.0, 0.0, 1.7], [0.0, 0.0, 1.5], [0.0, -0.2, 1.45], [0.1, -0.3, 1.2], [0.3, -0.3, 1.0 + 0.01 * i]]
        m = BodyKeypoints(header=kp.header(), names=NAMES, points=pts, confidence=[1.0] * 5)
        kp.put(m)
        sent.append(m)
        head.put(HeadPose(header=head.header(), pan=0.01 * i, tilt=0.0))
        state.put(JointState(header=state.header(), names=joints, q=[0.01 * i] * len(joints),
                             qd=[0.0] * len(joints), tau=[0.0] * len(joints)))
        status.put(ServoStatus(header=status.header(), mode="tracking" if i < 10 else "floating", contact=i >= 10,
                               residual=0.1 * i, threshold=1.0))
        if i % 20 == 0:
            audit.put(AuditEntry(header=audit.header(), operator="alice", client="browser 0 (127.0.0.1)",
                                 command="servo resume", outcome="done", answer="resume sent"))
        i += 1
        time.sleep(0.05)


@pytest.fixture(scope="module")
def mbus():
    b = TestBus()
    yield b
    b.close()


@pytest.fixture(scope="module")
def recording(mbus: TestBus, tmp_path_factory: pytest.TempPathFactory) -> tuple[Path, list]:
    bus = mbus
    out = tmp_path_factory.mktemp("rec") / "session.rrd"
    proc = subprocess.Popen([*KAGAMI, "record", str(out), "--duration", "6", "--profile", "talos", *bus.client_args()],
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    bus.wait_alive("recorder", True, 60)
    time.sleep(1.0)  # the recorder's subscriptions propagate
    stop = threading.Event()
    sent: list = []
    feeder = threading.Thread(target=_feed, args=(bus, stop, sent), daemon=True)
    feeder.start()
    try:
        _, err = proc.communicate(timeout=90)
    finally:
        stop.set()
        feeder.join(5)
        if proc.poll() is None:
            proc.kill()
    assert proc.returncode == 0, err
    assert "wrote" in err
    return out, sent


def test_record_writes_a_valid_rerun_file(recording: tuple[Path, list]) -> None:
    out, sent = recording
    assert out.exists() and out.stat().st_size > 0
    rerun_cli = shutil.which("rerun", path=str(Path(sys.executable).parent))
    if rerun_cli:
        verify = subprocess.run([rerun_cli, "rrd", "verify", str(out)], capture_output=True, text=True, timeout=120)
        assert verify.returncode == 0, verify.stderr
    entities = {c.entity_path for c in RrdReader(out).stream().to_chunks()}
    assert "/human/keypoints" in entities and "/human/skeleton" in entities
    assert "/plots/head/pan" in entities and "/log/servo" in entities
    assert "/log/audit" in entities, "the console's audit trail must be in the recording"
    assert any(e.startswith("/robot/") for e in entities), "robot meshes missing"
    raw = read_raw(out)
    kinds = {s for _, s, _ in raw}
    assert kinds == {"human/keypoints", "human/head"}
    times = [t for t, _, _ in raw]
    assert times == sorted(times)
    n_kp = sum(1 for _, s, _ in raw if s == "human/keypoints")
    assert n_kp >= 0.8 * len(sent) - 25  # all but the ones sent before/after the recording window


def test_replay_feeds_human_streams_back(recording: tuple[Path, list], mbus: TestBus) -> None:
    out, sent = recording
    bus = mbus
    raw = [r for r in read_raw(out) if r[1] == "human/keypoints"]
    got = bus.collect("human/keypoints", BodyKeypoints)
    proc = subprocess.run([*KAGAMI, "replay", str(out), "--speed", "4", *bus.client_args()],
                          capture_output=True, text=True, timeout=120)
    assert proc.returncode == 0, proc.stderr
    msgs = got.wait_count(max(1, len(raw) // 2), timeout=30)
    assert all(m.header.source == "replay" for m in msgs)
    by_z = {round(m.points[4][2], 4) for m in sent}
    assert {round(m.points[4][2], 4) for m in msgs} <= by_z  # the same motion, re-stamped


def test_replay_errors_are_clear(tmp_path: Path) -> None:
    missing = subprocess.run([*KAGAMI, "replay", str(tmp_path / "nope.rrd")], capture_output=True, text=True,
                             timeout=60)
    assert missing.returncode == 2 and "does not exist" in missing.stderr
    bad = subprocess.run([*KAGAMI, "record", str(tmp_path / "x.txt")], capture_output=True, text=True, timeout=60)
    assert bad.returncode == 2 and ".rrd" in bad.stderr
