"""The console's control panel in viser: e-stop, mode badge, command box with history, robot
controls, services panel and live plots. Widgets are created on the server, so every browser
that connects shares them. Button callbacks call an :class:`Operator` (the service's publisher
side) through :meth:`Operator.run` with the clicking browser's id, which checks that browser may
send the command (one operator in control, :mod:`kagami.console.control`) and audits it; a
ValueError (refused or invalid) is shown next to the control, never swallowed.
"""

from __future__ import annotations

import time
from collections.abc import Callable
from typing import Protocol

import numpy as np
import viser

from . import render
from .actions import PUSH_DIRECTIONS, PushSpec
from .badge import Badge
from .health_board import ServiceRow
from .history import Entry
from .skeleton import NudgeTarget


class Operator(Protocol):
    """What the buttons do (implemented by the service; each returns a short confirmation)."""

    def servo(self, action: str) -> str: ...
    def say(self, text: str) -> str: ...
    def hand(self, side: str, action: str) -> str: ...
    def source(self, action: str, source: str, item: str) -> str: ...
    def push(self, spec: PushSpec) -> str: ...
    def run(self, client: int | None, command: str, action: Callable[[], str]) -> str:
        """Run ``action`` for browser ``client`` if it may send ``command``; ValueError if not."""
        ...
    def take_control(self, client: int | None) -> str: ...
    def release_control(self, client: int | None) -> str: ...


TEXT_SETTLE_S = 1.0
"""How long Send waits for a typed text still in flight from the browser."""

WARN = "⚠"
"""An Operator confirmation starting with this is shown as a warning (sent, but nobody listens)."""

PLOTS: dict[str, tuple[str, tuple[dict, ...]]] = {
    "tracking": ("Joint tracking error: max |q_r − q| (rad)", ({"label": "t (s)"},
                 {"label": "error", "stroke": "#e03131", "width": 2})),
    "jitter": ("Servo loop jitter (ms)", ({"label": "t (s)"}, {"label": "p50", "stroke": "#1971c2", "width": 2},
               {"label": "p99", "stroke": "#f08c00", "width": 2})),
    "latency_reference": ("Latency keypoints → joint reference (ms)", ({"label": "t (s)"},
                          {"label": "ms", "stroke": "#2f9e44", "width": 2})),
    "latency_state": ("Latency keypoints → robot state (ms)", ({"label": "t (s)"},
                      {"label": "ms", "stroke": "#862e9c", "width": 2})),
}
"""Live plots: title and uPlot series (x = seconds before now)."""


def _empty(n: int) -> tuple[np.ndarray, ...]:
    return tuple(np.zeros(0) for _ in range(n))


class ConsoleUi:
    """Builds the panel once; ``show_*`` methods update it (called from the panel loop)."""

    def __init__(self, server: viser.ViserServer, op: Operator, *, robot_name: str, push_bodies: dict[str, str],
                 clips: tuple[str, ...] = ()) -> None:
        self.server = server
        self.op = op
        gui = server.gui
        gui.configure_theme(control_width="large", show_share_button=False, dark_mode=False)
        gui.set_panel_label(f"Kagami console · {robot_name}")
        # ---- always visible: its own floating panel (never scrolled away with the tabs)
        safety = gui.add_panel()
        with safety.add_tab("Safety", viser.Icon.HAND_STOP):
            self.estop = gui.add_button("EMERGENCY STOP", color="red", icon=viser.Icon.HAND_STOP,
                                        hint="Emergency stop (also: Esc key): sent straight to the servo, "
                                             "latches until Reset")
            self.estop.on_click(lambda ev: self._do(self.feedback, ev, "servo estop", lambda: op.servo("estop")))
            self.badge = gui.add_html(render.badge_html(Badge("unknown", "NO SERVO", "#868e96", "starting", None,
                                                              False)))
            self.servo_buttons = gui.add_button_group("Servo", ("Resume", "Stop", "Reset"),
                                                      hint="Resume tracking · hold posture · release a latched e-stop")
            self.servo_buttons.on_click(lambda ev: self._do(self.feedback, ev, f"servo {ev.target.value.lower()}",
                                                            lambda: op.servo(ev.target.value.lower())))
            self.feedback = gui.add_html(self._note(""))
            self.control_info = gui.add_html(render.control_html(None))
            self.control_buttons = gui.add_button_group("Control", ("Take control", "Release"))
            self.control_buttons.on_click(lambda ev: self._control(ev))
        safety.float(x=15, y=-80, width=330)  # bottom left, above the axes gizmo
        self.safety = safety
        hotkey = gui.add_command("Emergency stop", description="send an e-stop to the servo", hotkey="escape",
                                 icon=viser.Icon.HAND_STOP)
        hotkey.on_trigger(lambda ev: self._do(self.feedback, ev, "servo estop", lambda: op.servo("estop")))
        tabs = gui.add_tab_group()
        # ---- command
        with tabs.add_tab("Command", viser.Icon.MESSAGE):
            self.command = gui.add_text("Command", initial_value="",
                                        hint="e.g. 'open left hand', 'move right hand forward', 'stop', 'resume'")
            self.send = gui.add_button("Send", icon=viser.Icon.SEND)
            self.send.on_click(lambda ev: self._say(ev))
            self.command_note = gui.add_html(self._note(""))
            self.history = gui.add_html(render.history_html([]))
            self.nudge_panel = gui.add_html(render.nudges_html([], None))
        # ---- robot
        with tabs.add_tab("Robot", viser.Icon.ROBOT):
            self.hands = {}
            for side in ("left", "right"):
                group = gui.add_button_group(f"{side.capitalize()} hand", ("Open", "Close"))
                group.on_click(lambda ev, s=side: self._do(self.robot_note, ev, f"hand {s} {ev.target.value.lower()}",
                                                           lambda: op.hand(s, ev.target.value.lower())))
                self.hands[side] = group
            self.source_kind = gui.add_dropdown("Motion source", ("synthetic", "bvh"), initial_value="synthetic")
            self.clip = (gui.add_dropdown("BVH clip", clips, initial_value=clips[0]) if clips
                         else gui.add_text("BVH clip", initial_value="", hint="clip file the perception service can read"))
            self.motion = gui.add_button_group("Motion", ("Start", "Stop"))
            self.motion.on_click(lambda ev: self._do(self.robot_note, ev, f"motion {ev.target.value.lower()}",
                                                     lambda: op.source(ev.target.value.lower(), self.source_kind.value,
                                                                       str(self.clip.value))))
            self.push_arm = gui.add_dropdown("Push arm", tuple(push_bodies), initial_value=next(iter(push_bodies)))
            self.push_dir = gui.add_dropdown("Direction", tuple(PUSH_DIRECTIONS), initial_value="backward")
            self.push_force = gui.add_number("Force (N)", 40.0, min=1.0, max=500.0, step=1.0)
            self.push_time = gui.add_number("Duration (s)", 0.5, min=0.05, max=10.0, step=0.05)
            self.push_button = gui.add_button("Push the arm", icon=viser.Icon.HAND_FINGER,
                                              hint="Sends an ExternalWrench to the simulator: watch the mode go floating")
            self.push_button.on_click(lambda ev: self._do(self.robot_note, ev, "push", lambda: op.push(PushSpec(
                push_bodies[self.push_arm.value], self.push_dir.value, float(self.push_force.value),
                float(self.push_time.value)))))
            self.robot_note = gui.add_html(self._note(""))
            self.show_ghost = gui.add_checkbox("Show reference ghost", True)
            self.show_human = gui.add_checkbox("Show human skeleton", True)
            self.collision = gui.add_html(render.collision_html(None, None, False))
        # ---- depth camera (the detector's input and its keypoints)
        with tabs.add_tab("Depth", viser.Icon.CAMERA):
            self.depth_note = gui.add_html(self._depth_note(False, ""))
            self.depth_image = gui.add_image(np.zeros((120, 160, 3), np.uint8), label="sensor/depth", format="jpeg",
                                             jpeg_quality=80, visible=False)
        # ---- services
        with tabs.add_tab("Services", viser.Icon.HEART_RATE_MONITOR):
            self.services = gui.add_html(render.services_html([]))
        # ---- plots
        with tabs.add_tab("Plots", viser.Icon.CHART_LINE):
            gui.add_html('<div style="font-size:0.8em;color:#868e96">last 30 s; empty until the stream appears</div>')
            self.plots = {
                name: gui.add_uplot(_empty(len(series)), series, title=title, height=150,
                                    scales={"x": {"time": False}}, legend={"show": len(series) > 2})
                for name, (title, series) in PLOTS.items()}
        self._last_html: dict[int, str] = {}

    # ------------------------------------------------------------------ helpers
    @staticmethod
    def _note(text: str, ok: bool = True) -> str:
        color = "#2f9e44" if ok and not text.startswith(WARN) else "#e03131"
        return f'<div class="note" style="font-size:0.85em;color:{color}">{text}</div>'

    def _do(self, where: viser.GuiHtmlHandle, ev: object, command: str, action: Callable[[], str]) -> None:
        try:
            self._set(where, self._note(render.escape(self.op.run(getattr(ev, "client_id", None), command, action))))
        except ValueError as exc:
            self._set(where, self._note(render.escape(str(exc)), ok=False))

    def _control(self, ev: object) -> None:
        client = getattr(ev, "client_id", None)
        take = getattr(getattr(ev, "target", None), "value", "") == "Take control"
        text = self.op.take_control(client) if take else self.op.release_control(client)
        self._set(self.feedback, self._note(render.escape(text)))

    def _say(self, ev: object) -> None:
        # the browser throttles text updates (50 ms) but not clicks: a click right after typing can
        # arrive first, so give the text a moment before calling the box empty
        deadline = time.monotonic() + TEXT_SETTLE_S
        while not str(self.command.value).strip() and time.monotonic() < deadline:
            time.sleep(0.02)
        text = str(self.command.value)
        try:
            msg = self.op.run(getattr(ev, "client_id", None), "say", lambda: self.op.say(text))
        except ValueError as exc:
            self._set(self.command_note, self._note(render.escape(str(exc)), ok=False))
            return
        self.command.value = ""
        self._set(self.command_note, self._note(render.escape(msg)))

    def _set(self, handle: viser.GuiHtmlHandle, html: str) -> None:
        """Update an HTML element only when its content changed (saves websocket traffic)."""
        if self._last_html.get(id(handle)) != html:
            self._last_html[id(handle)] = html
            handle.content = html

    # ------------------------------------------------------------------ updates
    def show_control(self, who: str | None) -> None:
        self._set(self.control_info, render.control_html(who))

    def show_badge(self, b: Badge) -> None:
        self._set(self.badge, render.badge_html(b))

    def show_history(self, entries: list[Entry] | tuple[Entry, ...]) -> None:
        self._set(self.history, render.history_html(entries))

    def show_nudges(self, targets: list[NudgeTarget], selected: str | None) -> None:
        self._set(self.nudge_panel, render.nudges_html(targets, selected))

    def show_services(self, rows: list[ServiceRow]) -> None:
        self._set(self.services, render.services_html(rows))

    def show_collision(self, pair: tuple[str, str] | None, distance: float | None, warn: bool) -> None:
        self._set(self.collision, render.collision_html(pair, distance, warn))

    @staticmethod
    def _depth_note(seen: bool, text: str) -> str:
        if not seen:
            return ('<div class="depth-note" data-depth="none" style="font-size:0.85em;color:#868e96">'
                    'no depth camera</div>')
        return (f'<div class="depth-note" data-depth="live" style="font-size:0.8em;color:#495057">'
                f'{render.escape(text)}</div>')

    def show_depth(self, picture: np.ndarray | None, seen: bool, text: str = "") -> None:
        """Show a new depth picture (None: keep the last one); ``seen`` False hides it: no depth camera."""
        if picture is not None:
            self.depth_image.image = picture
        if self.depth_image.visible != seen:
            self.depth_image.visible = seen
        self._set(self.depth_note, self._depth_note(seen, text))

    def show_plot(self, name: str, data: tuple[np.ndarray, ...]) -> None:
        if len(data[0]) < 2:
            return
        self.plots[name].data = data
