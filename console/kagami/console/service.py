"""Kagami operator console: the robot, the human and every service's health in the browser (viser).

Open the printed URL (it carries the login token, like a notebook server's). The console binds to
localhost unless ``--host`` says otherwise; on any other address a login token is required
(``--token`` / ``KAGAMI_CONSOLE_TOKEN``, or a new random one printed at start) and the WebSocket
is accepted only from the page's own origin. Several browsers may watch at once; they share one
panel; one of them at a time is in control (Take control), the others may only e-stop (or stop).
Every command is audited on ``console/audit`` (who, when, what, the answer).
"""

from __future__ import annotations

import re
import secrets
import sys
import time
from collections.abc import Callable
from dataclasses import dataclass
from typing import Literal

import viser

from kagami.protocol import (AuditEntry, BodyKeypoints, DepthImage, ExternalWrench, HandCommand, JointReference,
                             JointState,
                             RetargetStatus, ServiceHealth, ServoCommand, ServoStatus, SourceControl, SpeechCommand,
                             TaskFrame, Utterance)
from kagami.runtime import Node, Publisher, opt, profile_opt, run_service

from . import actions
from .actions import PushSpec
from .badge import badge
from .control import ControlDesk
from .depthfeed import DepthFeed
from .depthview import Camera, depth_view
from .gate import Policy, Refusal, is_loopback
from .history import validate_text
from .robot import ConsoleRobot, load_robot
from .scene import RobotScene
from .state import ConsoleState
from .ui import WARN, ConsoleUi
from .views import SceneTracker
from .webgate import gated_server, remote_address

TOKEN_CHARS = re.compile(r"^[A-Za-z0-9._~-]{16,200}$")


@dataclass(frozen=True)
class ConsoleConfig:
    host: str = opt("127.0.0.1", "address the web server binds (anything but loopback requires the login token)")
    port: int = opt(8080, "web server port (viser takes the next free one if taken; the URL is logged)")
    profile: str = profile_opt("robot profile (name or .toml path) whose model is drawn; 'none' draws no robot")
    render_hz: float = opt(30.0, "3-D scene update rate")
    panel_hz: float = opt(4.0, "text panels and plots update rate")
    collision_warn_m: float = opt(0.05, "highlight the nearest self-collision pair below this distance (m)")
    reply_timeout_s: float = opt(3.0, "a typed command without a parse after this long shows 'no reply'")
    servo_stale_s: float = opt(1.0, "ServoStatus older than this shows the mode as unknown")
    push_left: str = opt("arm_left_7_link", "body pushed by 'Push the arm' (left)")
    push_right: str = opt("arm_right_7_link", "body pushed by 'Push the arm' (right)")
    clips: tuple[str, ...] = opt((), "BVH clips offered for the bvh motion source (comma-separated; empty: free text)")
    depth_hz: float = opt(5.0, "depth view update rate (at most 10 Hz; 0: no depth view)")
    depth_width: int = opt(160, "depth view width in pixels (frames are downsampled by an integer step to "
                                "at most this)")
    depth_near_m: float = opt(0.5, "depth view colour range: nearest depth (red)")
    depth_far_m: float = opt(4.5, "depth view colour range: farthest depth (blue)")
    auth: Literal["auto", "token", "none"] = opt("auto", "login token: auto = required unless --host is loopback "
                                                       "(or --token is given); token = always; none = never "
                                                       "(loopback --host only)")
    token: str = opt("", "the login token (16+ of A-Z a-z 0-9 . _ ~ -; prefer KAGAMI_CONSOLE_TOKEN); empty: a new "
                         "random one each start, printed in the URL")
    allowed_origins: tuple[str, ...] = opt((), "extra Origins (scheme://host:port) whose pages may open the "
                                                "console's WebSocket, besides its own")


def login_policy(cfg: ConsoleConfig) -> Policy:
    """The gate's policy from the options; ValueError for a token that cannot be or a token-less
    console on a non-loopback address."""
    required = cfg.auth == "token" or (cfg.auth == "auto" and (bool(cfg.token) or not is_loopback(cfg.host)))
    if cfg.auth == "none" and not is_loopback(cfg.host):
        raise ValueError(f"--auth none is only allowed on a loopback --host, not {cfg.host!r}")
    if cfg.token and not TOKEN_CHARS.match(cfg.token):
        raise ValueError("--token must be 16 to 200 characters of A-Z a-z 0-9 . _ ~ -")
    token = (cfg.token or secrets.token_urlsafe(24)) if required else ""
    return Policy(token=token, origins=cfg.allowed_origins)


class Operator:
    """The publishing side of the buttons (see :class:`kagami.console.ui.Operator`)."""

    def __init__(self, node: Node, state: ConsoleState, server: viser.ViserServer, names: dict[int, str]) -> None:
        self.node, self.state, self.server, self.names = node, state, server, names
        self.desk = ControlDesk()
        self.audit_pub: Publisher[AuditEntry] = node.publisher("console/audit", AuditEntry)
        self.utter: Publisher[Utterance] = node.publisher("speech/utterance", Utterance)
        self.servo_pub: Publisher[ServoCommand] = node.publisher("servo/command", ServoCommand)
        self.hands: Publisher[HandCommand] = node.publisher("hands/command", HandCommand)
        self.control: Publisher[SourceControl] = node.publisher("perception/control", SourceControl)
        self.wrench: Publisher[ExternalWrench] = node.publisher("sim/wrench", ExternalWrench)

    @staticmethod
    def _heard(pub: Publisher, who: str, done: str) -> str:
        return done if pub.matched() else f"{WARN} {done}, but no {who} is listening"

    def servo(self, action: str) -> str:
        if action not in ("estop", "resume", "reset", "stop"):
            raise ValueError(f"unknown servo action {action!r}")
        self.servo_pub.put(actions.servo_command(self.servo_pub.header(), action, "console"))
        self.state.sent_servo(action)
        self.node.metrics.count(f"sent_{action}")
        self.node.log.info(f"servo {action} sent", extra={"action": action})
        return self._heard(self.servo_pub, "servo", "E-STOP sent to the servo" if action == "estop" else f"{action} sent")

    def say(self, text: str) -> str:
        clean = validate_text(text)
        header = self.utter.header()
        self.state.sent_utterance(clean, header)
        self.utter.put(actions.utterance(header, clean))
        return self._heard(self.utter, "speech service", f"sent “{clean}”")

    def hand(self, side: str, action: str) -> str:
        self.hands.put(actions.hand_command(self.hands.header(), side, action))
        return self._heard(self.hands, "servo", f"{side} hand: {action}")

    def source(self, action: str, source: str, item: str) -> str:
        self.control.put(actions.source_control(self.control.header(), action, source, item))
        return self._heard(self.control, "perception service", f"motion source {source}: {action}")

    def push(self, spec: PushSpec) -> str:
        self.wrench.put(actions.push(self.wrench.header(), spec))
        return self._heard(self.wrench, "simulator", f"pushing {spec.body} {spec.direction} with {spec.force_n:g} N "
                                                     f"for {spec.duration_s:g} s")

    # ---------------------------------------------------------------- control and audit
    def _client(self, client: int | None) -> str:
        return f"browser {client} ({remote_address(self.server, client)})" if client is not None else "server"

    def audit(self, client: int | None, command: str, outcome: str, answer: str) -> None:
        """Publish one audit entry and log it (``audit_<outcome>`` counters)."""
        entry = AuditEntry(header=self.audit_pub.header(), operator=self.desk.name_of(client)[:64],
                           client=self._client(client)[:128], command=command[:500], outcome=outcome,  # type: ignore[arg-type]
                           answer=answer[:500])
        self.audit_pub.put(entry)
        self.node.metrics.count(f"audit_{outcome}")
        self.node.log.info(f"audit: {command} -> {outcome}: {answer}",
                           extra={"operator": entry.operator, "client": entry.client, "command": command,
                                  "outcome": outcome})

    def run(self, client: int | None, command: str, action: Callable[[], str]) -> str:
        refusal = self.desk.refusal(client, command)
        if refusal is not None:
            self.audit(client, command, "refused", refusal)
            raise ValueError(refusal)
        try:
            answer = action()
        except ValueError as exc:
            self.audit(client, command, "error", str(exc))
            raise
        self.audit(client, command, "done", answer)
        return answer

    def take_control(self, client: int | None) -> str:
        if client is None:
            return "only a browser can take control"
        text = self.desk.take(client, self.names.get(client, ""), remote_address(self.server, client), time.time())
        self.audit(client, "take control", "control", text)
        return text

    def release_control(self, client: int | None) -> str:
        text = self.desk.release(client) if client is not None else None
        if text is None:
            return "this browser is not in control"
        self.audit(client, "release control", "control", text)
        return text

    def disconnected(self, client: int) -> None:
        text = self.desk.release(client, "disconnected: nobody is in control")
        if text is not None:
            self.audit(client, "release control", "control", text)


class ConsoleService:
    """Wires state, scene and panel to the node (created by :func:`setup`)."""

    def __init__(self, node: Node, cfg: ConsoleConfig) -> None:
        self.node, self.cfg = node, cfg
        if cfg.depth_hz > 10.0 or cfg.depth_width < 16 or not cfg.depth_far_m > cfg.depth_near_m:
            raise ValueError("depth view: --depth-hz must be at most 10, --depth-width at least 16 and "
                             "--depth-far-m larger than --depth-near-m")
        self.robot: ConsoleRobot | None = None if cfg.profile.lower() == "none" else load_robot(cfg.profile)
        if self.robot is not None and self.robot.mesh_errors:
            node.log.warning(f"{len(self.robot.mesh_errors)} visual meshes not loaded: {self.robot.mesh_errors[0]}")
        self.state = ConsoleState(reply_timeout_s=cfg.reply_timeout_s)
        self.policy = login_policy(cfg)
        self.server = gated_server(self.policy, self._refused, host=cfg.host, port=cfg.port, verbose=False)
        self.url = f"http://{cfg.host}:{self.server.get_port()}" + (f"/?token={self.policy.token}" if self.policy.token else "")
        self.names: dict[int, str] = {}
        self.ops = Operator(node, self.state, self.server, self.names)
        self.server.on_client_connect(self._connected)
        self.server.on_client_disconnect(lambda client: self.ops.disconnected(client.client_id))
        self.ui = ConsoleUi(self.server, self.ops, robot_name=self.robot.name if self.robot else "no robot model",
                            push_bodies={"left arm": cfg.push_left, "right arm": cfg.push_right}, clips=cfg.clips)
        self.scene = RobotScene(self.server, self.robot)
        self.tracker = SceneTracker(self.robot, warn_distance=cfg.collision_warn_m)
        s = self.state
        node.subscribe("robot/state", JointState, s.on_state)
        node.subscribe("retarget/reference", JointReference, s.on_reference)
        node.subscribe("human/keypoints", BodyKeypoints, s.on_keypoints)
        node.subscribe("sync/frame", TaskFrame, s.on_frame)
        node.subscribe("retarget/status", RetargetStatus, s.on_retarget)
        node.subscribe("servo/status", ServoStatus, s.on_servo)
        node.subscribe("speech/command", SpeechCommand, s.on_speech)
        node.subscribe("health/*", ServiceHealth, s.on_health)
        node.watch_alive(s.on_alive)
        self.depth = DepthFeed()
        self._depth_seen, self._depth_views = False, 0
        if cfg.depth_hz > 0:
            node.subscribe("sensor/depth", DepthImage, self.depth.on_image)
            node.subscribe("perception/depth/keypoints", BodyKeypoints, self.depth.on_keypoints)
            node.rate_loop(cfg.depth_hz, self.depth_tick, name="depth")
        node.add_counters(self.counters)
        node.rate_loop(cfg.render_hz, self.render, name="render")
        node.rate_loop(cfg.panel_hz, self.panels, name="panels")
        self._unknown_logged = False
        self._ghost = None
        if self.policy.token:
            node.log.info("console login token required (it is in the URL below; KAGAMI_CONSOLE_TOKEN sets it)")
        else:
            node.log.warning(f"console open to every local user without a token (loopback {cfg.host}; "
                             "--auth token or a non-loopback --host requires one)")
        print(f"Kagami console: open {self.url}", flush=True)

    def _refused(self, address: str, refusal: Refusal) -> None:
        self.node.metrics.count(f"web_refused_{refusal.status}")
        self.node.log.warning(f"web request from {address} refused ({refusal.status}): {refusal.body.decode().strip()[:120]}")

    def _connected(self, client: viser.ClientHandle) -> None:
        cid = client.client_id
        self.names[cid] = f"browser {cid}"
        name = client.gui.add_text("Your name", initial_value=self.names[cid],
                                   hint="shown to everyone and in the audit trail when you take control")
        name.on_update(lambda _: self.names.__setitem__(cid, str(name.value)))
        self.node.log.info(f"browser {cid} connected from {remote_address(self.server, cid)}")

    def counters(self) -> dict[str, int]:
        return {**self.state.counter_values(), "browsers": len(self.server.get_clients()),
                "depth_frames": self.depth.frames, "depth_keypoint_sets": self.depth.keypoint_sets,
                "depth_views": self._depth_views}

    def depth_tick(self, _tick: int) -> None:
        """Draw the newest depth frame (with its keypoints) when there is one; else 'no depth camera'."""
        now = time.monotonic()
        pick = self.depth.pick(now)
        if pick is None:
            if self._depth_seen and not self.depth.seen(now):
                self._depth_seen = False
                self.ui.show_depth(None, False)
            return
        img, kp, c = pick.image, pick.keypoints, self.cfg
        picture = depth_view(img.to_array(), Camera(img.fx, img.fy, img.cx, img.cy),
                             names=kp.names if kp else (), points=kp.points if kp else (),
                             confidence=kp.confidence if kp else (), max_width=c.depth_width,
                             near_m=c.depth_near_m, far_m=c.depth_far_m)
        found = sum(1 for x in kp.confidence if x > 0) if kp else 0
        text = (f"{img.width}x{img.height} {img.encoding} from {img.header.source}; "
                + (f"{found}/{len(kp.names)} keypoints" if kp else "no keypoints (is the detector running?)"))
        self._depth_seen = True
        self._depth_views += 1
        self.ui.show_depth(picture, True, text)

    def render(self, _tick: int) -> None:
        up = self.tracker.step(self.state.snapshot())
        if up.unknown_joints:
            self.state.counters["unknown_joint_names"] += 1
            if not self._unknown_logged:
                self._unknown_logged = True
                self.node.log.warning(f"joint names not in the {self.robot.name if self.robot else ''} model "
                                      f"(ignored): {', '.join(up.unknown_joints[:5])}")
        with self.server.atomic():
            if up.robot is not None:
                self.scene.pose_robot(up.robot)
                self.state.counters["robot_poses"] += 1
            if up.ghost is not None:
                self._ghost = up.ghost
            if self._ghost is not None and self.ui.show_ghost.value:  # a hidden ghost costs nothing
                self.scene.pose_ghost(self._ghost)
                self._ghost = None
            if up.skeleton is not None:
                self.scene.skeleton(up.skeleton if self.ui.show_human.value else None)
            if up.targets is not None:
                self.scene.targets(up.targets if self.ui.show_human.value else {})
            if up.nudges is not None:
                self.scene.nudges(up.nudges)
                self.ui.show_nudges(up.nudges, up.selected)
            if up.pair is not None:
                self.scene.highlight(up.pair.highlight, up.link_positions)
                self.ui.show_collision(up.pair.pair, up.pair.distance, up.pair.highlight is not None)

    def panels(self, _tick: int) -> None:
        now = time.monotonic()
        snap = self.state.snapshot(now)
        servo = snap.servo
        self.ui.show_badge(badge(servo.msg if servo else None, servo.at if servo else None, now,  # type: ignore[arg-type]
                                 servo_alive=snap.servo_alive, estop_sent_at=snap.estop_sent_at,
                                 stale_s=self.cfg.servo_stale_s))
        self.ui.show_history(snap.history)
        seat = self.ops.desk.seat
        self.ui.show_control(seat.who if seat is not None else None)
        with self.state.lock:
            rows = self.state.board.rows(now)
        self.ui.show_services(rows)
        self.scene.show_ghost(bool(self.ui.show_ghost.value))
        self.state.sample_latency(now)
        with self.state.lock:
            tracking = self.state.tracking.arrays(now)
            jitter = self.state.jitter.arrays(now)
            to_reference = self.state.latency_reference.arrays(now)
            to_state = self.state.latency_state.arrays(now)
        self.ui.show_plot("tracking", tracking)
        self.ui.show_plot("jitter", jitter)
        self.ui.show_plot("latency_reference", to_reference)
        self.ui.show_plot("latency_state", to_state)

    def close(self) -> None:
        self.server.stop()


def setup(node: Node, cfg: ConsoleConfig) -> ConsoleService:
    return ConsoleService(node, cfg)


def main(argv: list[str] | None = None) -> int:
    return run_service("console", ConsoleConfig, setup, argv, description=__doc__)


if __name__ == "__main__":
    sys.exit(main())
