"""State -> scene updates: what the render loop must change in the 3-D scene for a snapshot.

:class:`SceneTracker` remembers which message of each stream it last drew and returns only what
changed (``None`` = leave as is), so a 30 Hz render tick costs nothing while nothing arrives.
Keypoints older than ``human_stale_s`` hide the skeleton rather than freeze a stale pose.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from kagami.protocol import BodyKeypoints, JointReference, JointState, RetargetStatus, TaskFrame

from .collision import PairHighlight, highlight
from .robot import ConsoleRobot
from .skeleton import NudgeTarget, SkeletonView, confident, descriptor_targets, fit, nudge_targets, skeleton
from .state import Snapshot

HUMAN_STALE_S = 1.0
EMPTY_SKELETON = SkeletonView((), np.zeros((0, 3)), np.zeros((0, 2, 3)))


@dataclass(frozen=True)
class PairView:
    pair: tuple[str, str] | None
    distance: float | None
    highlight: PairHighlight | None


@dataclass(frozen=True)
class SceneUpdate:
    robot: np.ndarray | None = None
    """(G, 7) placements of the live robot."""
    ghost: np.ndarray | None = None
    """(G, 7) placements of the reference ghost."""
    unknown_joints: tuple[str, ...] = ()
    skeleton: SkeletonView | None = None
    targets: dict[str, np.ndarray] | None = None
    nudges: list[NudgeTarget] | None = None
    selected: str | None = None
    pair: PairView | None = None
    link_positions: dict[str, np.ndarray] | None = None


@dataclass
class SceneTracker:
    robot: ConsoleRobot | None
    warn_distance: float = 0.05
    human_stale_s: float = HUMAN_STALE_S
    _seen: dict[str, int] = field(default_factory=dict)
    _human_visible: bool = False
    _q_state: np.ndarray | None = None

    def _new(self, snap: Snapshot, stream: str) -> bool:
        v = snap.version.get(stream, 0)
        if v != self._seen.get(stream, 0):
            self._seen[stream] = v
            return True
        return False

    def step(self, snap: Snapshot) -> SceneUpdate:
        out: dict[str, object] = {}
        r = self.robot
        unknown: list[str] = []
        if r is not None and snap.state is not None and self._new(snap, "state"):
            js: JointState = snap.state.msg  # type: ignore[assignment]
            q, unk = r.poser.configuration(js.names, js.q)
            self._q_state = q
            out["robot"] = r.poser.placements(q)
            unknown += unk
        if r is not None and snap.reference is not None and self._new(snap, "reference"):
            ref: JointReference = snap.reference.msg  # type: ignore[assignment]
            q, unk = r.poser.configuration(ref.names, ref.q)
            out["ghost"] = r.poser.placements(q)
            unknown += unk
        kp = snap.keypoints
        human_fresh = kp is not None and snap.now - kp.at <= self.human_stale_s
        maps = r.maps if r is not None else {}
        if human_fresh and self._new(snap, "keypoints"):
            points = confident(kp.msg)  # type: ignore[union-attr, arg-type]
            f = fit(points, maps)
            out["skeleton"] = skeleton(points, f) if f is not None else EMPTY_SKELETON
            out["targets"] = descriptor_targets(points, maps)
            self._human_visible = True
        elif not human_fresh and self._human_visible:
            out["skeleton"], out["targets"] = EMPTY_SKELETON, {}
            self._human_visible = False
        if snap.frame is not None and self._new(snap, "frame"):
            frame: TaskFrame = snap.frame.msg  # type: ignore[assignment]
            kmsg: BodyKeypoints | None = kp.msg if kp is not None else None  # type: ignore[assignment]
            out["nudges"] = nudge_targets(frame, maps, kmsg)
            out["selected"] = frame.selected
        if snap.retarget is not None and self._new(snap, "retarget"):
            st: RetargetStatus = snap.retarget.msg  # type: ignore[assignment]
            pair = tuple(st.nearest_pair) if len(st.nearest_pair) == 2 else None
            h = highlight(st, r.poser.names, r.poser.links, self.warn_distance) if r is not None else None
            out["pair"] = PairView(pair, st.nearest_distance, h)  # type: ignore[arg-type]
            if h is not None and r is not None:
                q = self._q_state if self._q_state is not None else r.q_reference
                out["link_positions"] = r.poser.link_positions(q)
        return SceneUpdate(unknown_joints=tuple(unknown), **out)  # type: ignore[arg-type]
