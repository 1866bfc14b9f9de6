"""What each Kagami message looks like in a rerun recording (pure: no Zenoh).

:func:`logs_for` maps one message to ``(entity_path, archetype)`` pairs; the recorder logs them
at the message's source wall-clock time on the ``time`` timeline. Entities:

- ``human/keypoints`` points (+ ``human/skeleton`` bones) in the human frame
- ``task/targets``, ``task/nudges`` from the synchronized task frame
- ``plots/<group>/<name>`` scalar series: head angles, joint references/states/torques, servo
  residual and jitter, retarget nearest distance, service rates
- ``log/<source>`` text events: speech parses and rejections, servo mode changes
- ``sim/contacts`` contact forces as arrows
- ``raw/<key suffix>`` the raw JSON of the human streams, which ``kagami replay`` reads back
"""

from __future__ import annotations

from collections.abc import Iterator

import numpy as np
import rerun as rr

from kagami import protocol as p

REPLAYABLE: tuple[str, ...] = ("human/keypoints", "human/head", "speech/utterance")
"""Keys whose raw payloads are stored so a recording can be fed back into the stack."""

BONES: tuple[tuple[str, str], ...] = (
    ("head", "neck"), ("neck", "left_shoulder"), ("neck", "right_shoulder"), ("left_shoulder", "left_elbow"),
    ("left_elbow", "left_wrist"), ("right_shoulder", "right_elbow"), ("right_elbow", "right_wrist"),
    ("neck", "waist"),
)

Log = tuple[str, object]


def raw_entity(suffix: str) -> str:
    return f"raw/{suffix}"


def _scalars(group: str, names: list[str], values: list[float]) -> Iterator[Log]:
    for name, value in zip(names, values):
        yield f"plots/{group}/{name}", rr.Scalars(float(value))


def logs_for(suffix: str, msg: p.Message, previous_mode: str | None = None) -> list[Log]:
    """Rerun logs of one message received on ``kagami/<robot>/<suffix>``."""
    out: list[Log] = []
    if isinstance(msg, p.BodyKeypoints):
        pts = np.asarray(msg.points, dtype=float).reshape(-1, 3)
        out.append(("human/keypoints", rr.Points3D(pts, labels=msg.names, radii=0.02)))
        index = {n: i for i, n in enumerate(msg.names)}
        strips = [[pts[index[a]], pts[index[b]]] for a, b in BONES if a in index and b in index]
        if strips:
            out.append(("human/skeleton", rr.LineStrips3D(strips, radii=0.008)))
    elif isinstance(msg, p.HeadPose):
        out += _scalars("head", ["pan", "tilt"], [msg.pan, msg.tilt])
        out.append(("plots/head/tracked", rr.Scalars(1.0 if msg.tracked else 0.0)))
    elif isinstance(msg, p.TaskFrame):
        if msg.descriptors:
            out.append(("task/targets", rr.Points3D([d.position for d in msg.descriptors],
                                                    labels=[d.name for d in msg.descriptors], radii=0.015)))
        if msg.nudges:
            out.append(("task/nudges", rr.TextLog(", ".join(f"{n.descriptor} {n.offset}" for n in msg.nudges))))
        out.append(("plots/sync/body_valid", rr.Scalars(1.0 if msg.body_valid else 0.0)))
    elif isinstance(msg, p.JointReference):
        out += _scalars("reference", msg.names, msg.q)
    elif isinstance(msg, p.JointState):
        out += _scalars("state", msg.names, msg.q)
        out += _scalars("torque", msg.names, msg.tau)
    elif isinstance(msg, p.JointCommand):
        out += _scalars("command", msg.names, msg.position)
    elif isinstance(msg, p.ServoStatus):
        out.append(("plots/servo/residual", rr.Scalars(msg.residual)))
        out.append(("plots/servo/contact", rr.Scalars(1.0 if msg.contact else 0.0)))
        if msg.loop is not None:
            out.append(("plots/servo/jitter_ms_p99", rr.Scalars(msg.loop.jitter_ms_p99)))
        if msg.mode != previous_mode:
            level = rr.TextLogLevel.WARN if msg.mode in ("floating", "halted", "estop") else rr.TextLogLevel.INFO
            out.append(("log/servo", rr.TextLog(f"mode {msg.mode}: {msg.reason}", level=level)))
    elif isinstance(msg, p.SpeechCommand):
        if isinstance(msg.command, p.RejectionSpec):
            out.append(("log/speech", rr.TextLog(f"rejected {msg.text!r}: {msg.command.reason}",
                                                 level=rr.TextLogLevel.WARN)))
        else:
            out.append(("log/speech", rr.TextLog(f"{msg.text!r} -> {msg.describe or type(msg.command).__name__}")))
    elif isinstance(msg, p.RetargetStatus):
        if msg.nearest_distance is not None:
            out.append(("plots/retarget/nearest_distance", rr.Scalars(msg.nearest_distance)))
    elif isinstance(msg, p.ContactReport):
        if msg.contacts:
            out.append(("sim/contacts", rr.Arrows3D(origins=[c.position for c in msg.contacts],
                                                    vectors=[np.asarray(c.force) * 0.01 for c in msg.contacts],
                                                    labels=[f"{c.body}-{c.other}" for c in msg.contacts])))
        else:
            out.append(("sim/contacts", rr.Clear(recursive=False)))
    elif isinstance(msg, p.ServiceHealth):
        out += _scalars(f"rates/{msg.service}", list(msg.rates_out), list(msg.rates_out.values()))
    elif isinstance(msg, p.Utterance):
        out.append(("log/operator", rr.TextLog(f"{msg.operator}: {msg.text}")))
    elif isinstance(msg, p.AuditEntry):
        level = rr.TextLogLevel.WARN if msg.outcome in ("refused", "error") else rr.TextLogLevel.INFO
        out.append(("log/audit", rr.TextLog(f"{msg.operator} [{msg.client}] {msg.command} -> {msg.outcome}: "
                                            f"{msg.answer}", level=level)))
    return out
