"""The 3-D scene in viser: the robot (live joint state), its reference ghost, the human skeleton,
descriptor and nudge targets, and the nearest self-collision pair.

One scene frame per visual geometry is moved each render tick (poses from
:mod:`kagami.robot.poser`); meshes are sent once. Handles are created on the server, so
every connected browser sees the same scene.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np
import viser

from .collision import PairHighlight
from .robot import ConsoleRobot
from .skeleton import NudgeTarget, SkeletonView

GHOST_RGB = (120, 190, 255)
GHOST_OPACITY = 0.3
HIGHLIGHT_RGB = (240, 40, 40)
BONE_RGB = (250, 160, 20)
TARGET_RGB = (250, 160, 20)
NUDGE_RGB = (200, 40, 220)
POSE_EPS = 1e-6


class _Body:
    """Frames + meshes of one copy of the robot under ``root``."""

    def __init__(self, server: viser.ViserServer, robot: ConsoleRobot, root: str, *,
                 rgb: tuple[int, int, int] | None, opacity: float | None) -> None:
        self.frames: dict[str, viser.FrameHandle] = {}
        self.meshes: dict[str, viser.MeshHandle] = {}
        self.rgb: dict[str, tuple[int, int, int]] = {}
        names = robot.poser.names
        self.index = [names.index(p.name) for p in robot.parts]
        for part in robot.parts:
            frame = server.scene.add_frame(f"{root}/{part.name}", show_axes=False)
            color = rgb or part.rgb
            mesh = server.scene.add_mesh_simple(f"{root}/{part.name}/mesh", part.vertices, part.faces,
                                                color=color, opacity=opacity, cast_shadow=False,
                                                receive_shadow=False)
            self.frames[part.name] = frame
            self.meshes[part.name] = mesh
            self.rgb[part.name] = color
        self.parts = [p.name for p in robot.parts]
        self._last: np.ndarray | None = None
        self._lit: set[str] = set()

    def pose(self, placements: np.ndarray) -> int:
        """Move the frames whose placement changed (one vectorized test); returns how many moved."""
        p = placements[self.index]
        if self._last is None:
            moved = np.ones(len(p), bool)
        else:
            moved = np.abs(p - self._last).max(axis=1) >= POSE_EPS
        for i in np.flatnonzero(moved):
            frame = self.frames[self.parts[i]]
            frame.wxyz = p[i, :4]
            frame.position = p[i, 4:]
        self._last = p.copy()
        return int(moved.sum())

    def light(self, names: set[str]) -> None:
        """Colour the named parts red, restore the others."""
        for name in self._lit - names:
            self.meshes[name].color = self.rgb[name]
        for name in names - self._lit:
            if name in self.meshes:
                self.meshes[name].color = HIGHLIGHT_RGB
        self._lit = set(names) & set(self.meshes)

    def visible(self, flag: bool) -> None:
        for m in self.meshes.values():
            m.visible = flag


class RobotScene:
    """Everything 3-D; methods are called from the render loop only."""

    def __init__(self, server: viser.ViserServer, robot: ConsoleRobot | None) -> None:
        self.server = server
        self.robot = robot
        server.scene.set_up_direction("+z")
        server.initial_camera.position = (2.6, -1.4, 0.9)
        server.initial_camera.look_at = (0.0, 0.0, 0.1)
        server.scene.add_grid("/ground", width=4.0, height=4.0, cell_size=0.25,
                              position=(0.0, 0.0, robot.poser.extent()[0] if robot else 0.0))
        self.body = _Body(server, robot, "/robot", rgb=None, opacity=None) if robot else None
        self.ghost = _Body(server, robot, "/ghost", rgb=GHOST_RGB, opacity=GHOST_OPACITY) if robot else None
        self._bones: viser.LineSegmentsHandle | None = None
        self._bone_count = -1
        self._targets: dict[str, viser.IcosphereHandle] = {}
        self._nudges: dict[str, tuple[viser.IcosphereHandle, viser.LabelHandle]] = {}
        self._nudge_lines: viser.LineSegmentsHandle | None = None
        self._nudge_count = -1
        self._pair_line: viser.LineSegmentsHandle | None = None
        if robot is not None:
            for name in robot.maps:
                self._targets[name] = server.scene.add_icosphere(f"/targets/{name}", radius=0.02, color=TARGET_RGB,
                                                                 opacity=0.8, visible=False)
        if self.ghost is not None:  # hidden until the first JointReference arrives
            self.ghost.pose(robot.poser.placements(robot.q_reference))  # type: ignore[union-attr]
            self.ghost.visible(False)
        self._ghost_wanted = True
        self._ghost_seen = False
        if self.body is not None:
            self.body.pose(robot.poser.placements(robot.q_reference))  # type: ignore[union-attr]

    # ------------------------------------------------------------------ robot
    def pose_robot(self, placements: np.ndarray) -> int:
        return self.body.pose(placements) if self.body else 0

    def pose_ghost(self, placements: np.ndarray) -> int:
        if self.ghost is None:
            return 0
        if not self._ghost_seen:
            self._ghost_seen = True
            self.ghost.visible(self._ghost_wanted)
        return self.ghost.pose(placements)

    def show_ghost(self, flag: bool) -> None:
        """Show or hide the ghost (it stays hidden until a reference has arrived)."""
        if self.ghost and flag != self._ghost_wanted:
            self._ghost_wanted = flag
            if self._ghost_seen:
                self.ghost.visible(flag)

    def highlight(self, h: PairHighlight | None, link_positions: dict[str, np.ndarray] | None) -> None:
        if self.body is None:
            return
        names = set() if h is None else {self.robot.poser.names[i] for i in h.parts}  # type: ignore[union-attr]
        self.body.light(names)
        if self._pair_line is not None:
            self._pair_line.remove()
            self._pair_line = None
        if h is not None and link_positions and h.links[0] in link_positions and h.links[1] in link_positions:
            pts = np.array([[link_positions[h.links[0]], link_positions[h.links[1]]]], np.float32)
            self._pair_line = self.server.scene.add_line_segments("/collision/pair", pts, HIGHLIGHT_RGB, thickness=0.01)

    # ------------------------------------------------------------------ human side
    def skeleton(self, view: SkeletonView | None) -> None:
        segs = np.zeros((0, 2, 3), np.float32) if view is None else view.segments.astype(np.float32)
        if len(segs) != self._bone_count:
            if self._bones is not None:
                self._bones.remove()
                self._bones = None
            if len(segs):
                self._bones = self.server.scene.add_line_segments("/human/bones", segs, BONE_RGB, thickness=0.012)
            self._bone_count = len(segs)
        elif self._bones is not None:
            self._bones.points = segs

    def targets(self, points: dict[str, np.ndarray]) -> None:
        for name, handle in self._targets.items():
            p = points.get(name)
            handle.visible = p is not None
            if p is not None:
                handle.position = p

    def nudges(self, targets: Sequence[NudgeTarget]) -> None:
        active = {t.descriptor: t for t in targets if t.target is not None}
        for name in list(self._nudges):
            if name not in active:
                for h in self._nudges.pop(name):
                    h.remove()
        for name, t in active.items():
            if name not in self._nudges:
                sphere = self.server.scene.add_icosphere(f"/nudges/{name}", radius=0.03, color=NUDGE_RGB, opacity=0.9)
                label = self.server.scene.add_label(f"/nudges/{name}/label", t.describe(), position=(0.0, 0.0, 0.05))
                self._nudges[name] = (sphere, label)
            sphere, label = self._nudges[name]
            sphere.position = t.target
            label.text = t.describe()
        segs = np.array([[t.base, t.target] for t in active.values()], np.float32).reshape(-1, 2, 3)
        if self._nudge_lines is not None and len(segs) != self._nudge_count:
            self._nudge_lines.remove()
            self._nudge_lines = None
        if len(segs) and self._nudge_lines is None:
            self._nudge_lines = self.server.scene.add_line_segments("/nudges/arrows", segs, NUDGE_RGB, thickness=0.008)
        elif self._nudge_lines is not None:
            self._nudge_lines.points = segs
        self._nudge_count = len(segs)
