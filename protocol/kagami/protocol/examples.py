"""One valid example of every message (documentation, ``kagami schema``, round-trip tests)."""

from __future__ import annotations

from . import messages as m

_H = m.Header(source="example", seq=7, stamp_ns=1_000_000_000, wall_ns=1_765_000_000_000_000_000,
              origin=m.Trace(source="perception", seq=3, stamp_ns=990_000_000, wall_ns=1_764_999_999_990_000_000))
_NAMES = ["arm_right_1_joint", "arm_right_2_joint"]


def example(message_type: type[m.Message]) -> m.Message:
    """A representative, valid instance of ``message_type``."""
    return _EXAMPLES[message_type]()


_DEPTH_MM = [0, 2500, 2510, 2520, 2490, 2480, 1200, 1210, 0, 2470, 2460, 2450]
"""A 4x3 frame, millimetres: two pixels without a return, a near blob in the middle row."""

_EXAMPLES = {
    m.DepthImage: lambda: m.DepthImage(
        header=_H, width=4, height=3, encoding="16UC1", fx=3.6, fy=3.6, cx=1.5, cy=1.0,
        data=b"".join(v.to_bytes(2, "little") for v in _DEPTH_MM)),
    m.BodyKeypoints: lambda: m.BodyKeypoints(
        header=_H, names=["head", "right_wrist"], points=[[0.0, 0.0, 1.7], [0.3, -0.2, 1.1]], confidence=[0.9, 0.8]),
    m.HeadPose: lambda: m.HeadPose(header=_H, pan=0.1, tilt=-0.05),
    m.AudioChunk: lambda: m.AudioChunk(header=_H, sample_rate=16000, start_sample=0, samples=bytes(640)),
    m.Utterance: lambda: m.Utterance(header=_H, text="move right hand forward 5 cm"),
    m.SpeechCommand: lambda: m.SpeechCommand(
        header=_H, text="move right hand forward 5 cm",
        command=m.NudgeSpec(descriptor="right_wrist", displacement=[0.05, 0.0, 0.0]),
        describe="nudge right_wrist by (+5.0, 0.0, 0.0) cm"),
    m.ServoCommand: lambda: m.ServoCommand(header=_H, action="estop", reason="console button"),
    m.HandCommand: lambda: m.HandCommand(header=_H, side="right", action="close"),
    m.TaskFrame: lambda: m.TaskFrame(
        header=_H, target_ns=950_000_000, body_valid=True, head_valid=False,
        descriptors=[m.DescriptorTarget(name="right_wrist", position=[0.3, -0.2, 1.1], velocity=[0.0, 0.1, 0.0])],
        nudges=[m.NudgeOffset(descriptor="right_wrist", offset=[0.05, 0.0, 0.0])], selected="right_wrist"),
    m.JointReference: lambda: m.JointReference(header=_H, names=_NAMES, q=[0.1, -0.2], qd=[0.0, 0.0], qdd=[0.0, 0.0]),
    m.JointCommand: lambda: m.JointCommand(header=_H, names=_NAMES, position=[0.1, -0.2], velocity=[0.0, 0.01]),
    m.Imu: lambda: m.Imu(header=_H, frame="torso_2_link", angular_velocity=[0.01, -0.02, 0.0],
                         linear_acceleration=[0.1, 0.0, 9.81]),
    m.JointState: lambda: m.JointState(header=_H, names=_NAMES, q=[0.1, -0.2], qd=[0.0, 0.0], tau=[1.5, -0.3]),
    m.ServoStatus: lambda: m.ServoStatus(
        header=_H, mode="tracking", contact=False, residual=0.4, threshold=2.0,
        loop=m.LoopStats(rate_hz=200.0, ticks=1000, missed=0, period_ms_p50=5.0, jitter_ms_p50=0.02,
                         jitter_ms_p99=0.3, compute_ms_p50=0.4, compute_ms_p99=0.9)),
    m.RetargetStatus: lambda: m.RetargetStatus(
        header=_H, nearest_pair=["arm_right_5_link", "leg_right_1_link"], nearest_distance=0.08,
        weight_names=_NAMES, weights=[1.0, 3.2]),
    m.ExternalWrench: lambda: m.ExternalWrench(header=_H, body="arm_right_7_link", force=[0.0, 30.0, 0.0]),
    m.ContactReport: lambda: m.ContactReport(
        header=_H, contacts=[m.Contact(body="arm_right_7_link", other="world", force=[0.0, 29.5, 0.0],
                                       position=[0.4, -0.3, 1.0])],
        applied=["arm_right_7_link"],
        objects=[m.ObjectPose(name="cube", position=[0.5, 0.0, 0.8], quaternion=[1.0, 0.0, 0.0, 0.0])]),
    m.SourceControl: lambda: m.SourceControl(header=_H, action="start", source="synthetic", item="wave"),
    m.ServiceHealth: lambda: m.ServiceHealth(
        header=_H, service="sync", state="ok", uptime_s=12.5, rates_in={"human/keypoints": 14.1},
        rates_out={"sync/frame": 200.0}, counters={"decode_errors": 0}),
    m.AuditEntry: lambda: m.AuditEntry(header=_H, operator="alice", client="browser 3 (10.0.0.7)",
                                       command="servo estop", outcome="done", answer="E-STOP sent to the servo"),
}
