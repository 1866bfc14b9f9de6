"""The console in a real browser (Debian chromium driven by Playwright, never a downloaded one).

The console runs with its login token (``--auth token``; the page is opened with the printed URL).
The first browser takes control and operates; a second browser watches: its Resume is refused,
its e-stop goes through; every command is on ``console/audit``.

Starts the console and the speech service on the test bus. The servo is stood in for (a real
servo needs a simulator or robot behind it): the test publishes ServoStatus (tracking, then estop
once the console's ServoCommand arrives), as the servo's contract says. The test's JointState moves the left elbow so the page shows a live robot.
"""

from __future__ import annotations

import math
import threading
import time
from pathlib import Path

import pytest

import numpy as np

from kagami.protocol import (HUMAN_KEYPOINTS, AuditEntry, BodyKeypoints, DepthImage, ExternalWrench, HandCommand,
                             JointState, LoopStats, ServoCommand, ServoStatus, SourceControl)

CHROMIUM = Path("/usr/bin/chromium")
HEADLESS = ["--headless=new", "--no-sandbox", "--use-angle=swiftshader", "--enable-unsafe-swiftshader"]
JOINTS = ["arm_left_1_joint", "arm_left_2_joint", "arm_left_4_joint", "arm_right_4_joint", "head_1_joint"]

pytestmark = pytest.mark.timeout(480)


class StandInServo:
    """Publishes ServoStatus at 10 Hz; latches estop when a ServoCommand estop arrives."""

    def __init__(self, bus) -> None:
        self.pub = bus.publisher("servo/status", ServoStatus)
        self.mode = "tracking"
        self.commands = bus.collect("servo/command", ServoCommand)
        self.stop = threading.Event()
        self.thread = threading.Thread(target=self.run, daemon=True)
        self.thread.start()

    def run(self) -> None:
        while not self.stop.wait(0.1):
            if any(c.action == "estop" for c in self.commands.messages):
                self.mode = "estop"
            loop = LoopStats(rate_hz=200.0, ticks=100, missed=0, period_ms_p50=5.0, jitter_ms_p50=0.05,
                             jitter_ms_p99=0.3, compute_ms_p50=0.4, compute_ms_p99=0.9)
            self.pub.put(ServoStatus(header=self.pub.header(), mode=self.mode, contact=False, residual=0.1,
                                     threshold=1.0, reason="e-stop from console" if self.mode == "estop" else "",
                                     loop=loop, tracking_error_max=0.02))


def robot_motion(bus, stop: threading.Event) -> None:
    """JointState at 50 Hz (left elbow bends) and a standing human's keypoints at 14 Hz."""
    state = bus.publisher("robot/state", JointState)
    kp = bus.publisher("human/keypoints", BodyKeypoints)
    names = ["head", "neck", "left_shoulder", "right_shoulder", "left_elbow", "right_elbow", "left_wrist",
             "right_wrist", "waist"]
    k = 0
    while not stop.wait(0.02):
        t = k * 0.02
        q = [0.3, 0.4, -1.0 - 0.5 * math.sin(t), -0.6, 0.2]
        state.put(JointState(header=state.header(), names=JOINTS, q=q, qd=[0.0] * 5, tau=[0.0] * 5))
        if k % 4 == 0:
            pts = [[0, 0, 1.70], [0, 0, 1.50], [0, 0.19, 1.45], [0, -0.19, 1.45], [0.05, 0.25, 1.18],
                   [0.25, -0.22, 1.30], [0.30, 0.28, 0.95], [0.45, -0.20, 1.45], [0, 0, 1.0]]
            kp.put(BodyKeypoints(header=kp.header(), names=names, points=pts, confidence=[1.0] * 9))
        k += 1


def send_command(page, text: str, tries: int = 3) -> None:
    """Type a command and press Send, as a person would: wait until the console confirms it sent
    it, and press again if not (viser's client sends typing and clicks through one 50 ms
    throttle, so on a loaded machine a click can be lost)."""
    box = page.locator("xpath=//label[normalize-space()='Command']/ancestor::div[.//input][1]//input")
    for _ in range(tries):
        box.fill(text)
        page.wait_for_timeout(300)
        page.get_by_role("button", name="Send").click()
        try:
            page.get_by_text(f"sent “{text}”").wait_for(timeout=15_000)
            return
        except Exception:  # noqa: BLE001 - not confirmed: type and press again
            continue
    raise AssertionError(f"the console never confirmed sending {text!r}")


def operate(browser, url: str, servo: StandInServo, artifacts_dir: Path, pages: list) -> None:
    """Type a command, see its parse; type a bad one, see the rejection; press the e-stop, see the
    mode change; screenshots of every tab."""
    page = browser.new_page(viewport={"width": 1280, "height": 800})
    pages.append(page)
    t0 = time.monotonic()
    page.goto(url)
    page.locator('#mode-badge[data-mode="tracking"]').wait_for(timeout=60_000)
    print(f"page ready in {time.monotonic() - t0:.1f} s")
    page.locator('#control[data-holder=""]').wait_for(timeout=20_000)  # nobody in control at start
    page.get_by_role("button", name="Take control").click()
    page.locator('#control[data-holder^="browser"]').wait_for(timeout=20_000)
    send_command(page, "open left hand")
    parsed = page.locator('.history-entry[data-status="parsed"]')
    parsed.wait_for(timeout=20_000)
    assert "open left hand" in parsed.first.inner_text()
    assert "open the left hand" in parsed.first.inner_text()
    send_command(page, "dance the tango")
    rejected = page.locator('.history-entry[data-status="rejected"]')
    rejected.wait_for(timeout=20_000)
    assert "rejected" in rejected.first.inner_text()
    print(f"parse and rejection shown {time.monotonic() - t0:.1f} s after page load", flush=True)
    page.get_by_role("button", name="EMERGENCY STOP").click()
    servo.commands.wait_for(lambda c: c.action == "estop" and c.header.source == "console", timeout=20)
    page.locator('#mode-badge[data-mode="estop"]').wait_for(timeout=20_000)
    assert page.locator("#mode-badge").inner_text().strip() == "E-STOP LATCHED"
    # the Esc key is an e-stop too (viser command-palette hotkey)
    page.mouse.click(300, 400)  # focus the 3-D view, not a text box
    page.keyboard.press("Escape")
    servo.commands.wait_for(lambda _: sum(1 for c in servo.commands.messages
                                          if c.action == "estop" and c.header.source == "console") >= 2, timeout=20)
    time.sleep(1.0)  # let the scene draw a few frames
    shot = artifacts_dir / "console.png"
    page.screenshot(path=str(shot))
    assert shot.stat().st_size > 10_000
    print(f"e-stop shown, screenshot at {time.monotonic() - t0:.1f} s", flush=True)
    page.get_by_role("tab", name="Services").click()
    page.locator('tr[data-service="console"][data-state="ok"]').wait_for(timeout=20_000)
    page.screenshot(path=str(artifacts_dir / "console-services.png"))
    page.get_by_role("tab", name="Plots").click()
    page.get_by_text("Servo loop jitter (ms)").wait_for(timeout=10_000)
    page.wait_for_timeout(3000)  # uPlot sizes itself once the tab is laid out
    page.screenshot(path=str(artifacts_dir / "console-plots.png"))
    print(f"services and plots tabs at {time.monotonic() - t0:.1f} s", flush=True)


def robot_controls(page, bus_out: dict) -> None:
    """Robot tab: each control publishes its message (hand, motion source, push the arm)."""
    page.get_by_role("tab", name="Robot").click()
    page.get_by_role("button", name="Push the arm").wait_for(timeout=20_000)
    page.get_by_role("button", name="Open").first.click()
    hand = bus_out["hands"].wait_for(lambda m: m.header.source == "console" and m.side == "left"
                                     and m.action == "open", timeout=20)  # (speech sends one too)
    assert hand.closure is None
    page.get_by_role("button", name="Start").click()
    src = bus_out["source"].wait_for(lambda m: m.action == "start", timeout=20)
    assert src.source == "synthetic"
    page.get_by_role("button", name="Push the arm").click()
    push = bus_out["wrench"].wait_for(timeout=20)
    assert push.body == "arm_left_7_link" and push.force == [-40.0, 0.0, 0.0] and push.duration_s == 0.5


def depth_frames(bus, stop: threading.Event) -> None:
    """A depth camera at 15 Hz (a box person at 2.5 m before a wall at 4 m) and the keypoints
    detected in each frame (header.origin = the frame's header), as camera and detector publish them."""
    cam = bus.publisher("sensor/depth", DepthImage)
    det = bus.publisher("perception/depth/keypoints", BodyKeypoints)
    depth = np.full((240, 320), 4.0, np.float32)
    depth[60:220, 130:190] = 2.5
    fx = fy = 260.0
    cx, cy = 159.5, 119.5
    pts = [[(u - cx) * 2.5 / fx, (v - cy) * 2.5 / fy, 2.5] for u, v in
           [(160, 70), (160, 95), (185, 100), (135, 100), (195, 140), (125, 140), (200, 175), (120, 175), (160, 160)]]
    while not stop.wait(1 / 15):
        img = DepthImage.from_array(cam.header(), depth, fx=fx, fy=fy, cx=cx, cy=cy)
        cam.put(img)
        det.put(BodyKeypoints(header=det.header(img.header.trace()), names=list(HUMAN_KEYPOINTS), points=pts,
                              confidence=[1.0] * 9, frame="depth_camera"))


def depth_view(page, bus, artifacts_dir: Path) -> None:
    """Depth tab: 'no depth camera' until frames come, then the picture with its keypoints, and
    'no depth camera' again once they stop."""
    page.get_by_role("tab", name="Depth").click()
    page.locator('.depth-note[data-depth="none"]').wait_for(timeout=20_000)
    stop = threading.Event()
    feeder = threading.Thread(target=depth_frames, args=(bus, stop), daemon=True)
    feeder.start()
    try:
        live = page.locator('.depth-note[data-depth="live"]')
        live.wait_for(timeout=30_000)
        page.get_by_text("9/9 keypoints").wait_for(timeout=30_000)
        page.locator("img").first.wait_for(timeout=10_000)
        page.wait_for_timeout(500)
        page.screenshot(path=str(artifacts_dir / "console-depth.png"))
    finally:
        stop.set()
        feeder.join(5)
    page.locator('.depth-note[data-depth="none"]').wait_for(timeout=20_000)


def second_browser(browser, url: str, first, pages: list, servo: StandInServo) -> None:
    """Another browser (its own chromium process) watching at the same time sees the same state and
    who is in control; it cannot resume (refused), but its e-stop goes through."""
    page = browser.new_page(viewport={"width": 800, "height": 600})
    pages.append(page)
    page.goto(url, timeout=120_000)
    page.locator('#mode-badge[data-mode="estop"]').wait_for(timeout=120_000)  # a second chromium, starved
    page.locator('.history-entry[data-status="rejected"]').wait_for(timeout=60_000)
    page.locator('.history-entry[data-status="parsed"]').wait_for(timeout=60_000)
    page.locator('#control[data-holder^="browser"]').wait_for(timeout=60_000)
    assert first.locator('#mode-badge[data-mode="estop"]').count() == 1  # the first is still there
    before = len(servo.commands.messages)
    page.get_by_role("button", name="Resume").click()
    page.locator(".note", has_text="refused:").first.wait_for(state="attached", timeout=60_000)
    page.get_by_role("button", name="EMERGENCY STOP").click()
    servo.commands.wait_for(lambda _: len(servo.commands.messages) > before, timeout=60)
    time.sleep(0.5)
    assert [c.action for c in servo.commands.messages[before:]] == ["estop"], "the watcher's resume went out"


def test_console_in_browser(bus, start_console, start_service, artifacts_dir) -> None:
    if not CHROMIUM.exists():
        pytest.skip("Debian chromium not installed (apt-get install chromium)")
    playwright = pytest.importorskip("playwright.sync_api")
    t_start = time.monotonic()
    console, url = start_console("--auth", "token")
    assert "?token=" in url
    print(f"console up in {time.monotonic() - t_start:.1f} s", flush=True)
    speech = start_service("speech")
    print(f"speech service ready at {time.monotonic() - t_start:.1f} s", flush=True)
    servo = StandInServo(bus)
    bus_out = {"hands": bus.collect("hands/command", HandCommand),
               "source": bus.collect("perception/control", SourceControl),
               "wrench": bus.collect("sim/wrench", ExternalWrench)}
    audit = bus.collect("console/audit", AuditEntry)
    stop = threading.Event()
    mover = threading.Thread(target=robot_motion, args=(bus, stop), daemon=True)
    mover.start()
    pages: list = []
    try:
        with playwright.sync_playwright() as p:
            browser = p.chromium.launch(executable_path=str(CHROMIUM), args=HEADLESS)
            other = None
            try:
                operate(browser, url, servo, artifacts_dir, pages)
                robot_controls(pages[0], bus_out)
                print(f"robot controls done at {time.monotonic() - t_start:.1f} s", flush=True)
                depth_view(pages[0], bus, artifacts_dir)
                print(f"depth view done at {time.monotonic() - t_start:.1f} s", flush=True)
                # two browser processes: pages of one chromium share its software GPU and starve
                other = p.chromium.launch(executable_path=str(CHROMIUM), args=HEADLESS)
                second_browser(other, url, pages[0], pages, servo)
                print(f"second browser done at {time.monotonic() - t_start:.1f} s", flush=True)
            except Exception as exc:
                print(f"failed: {type(exc).__name__}: {exc}", flush=True)
                for i, pg in enumerate(pages):  # what the browser showed when it failed (never masks the failure)
                    try:
                        (artifacts_dir / f"console-failed-{i}.html").write_text(pg.content())
                        pg.screenshot(path=str(artifacts_dir / f"console-failed-{i}.png"), timeout=60_000)
                    except Exception as diag:  # noqa: BLE001 - a starved browser: keep the original error
                        print(f"page {i}: no screenshot ({type(diag).__name__})", flush=True)
                (artifacts_dir / "console-failed.log").write_text(
                    console.output() + "\n--- speech ---\n" + speech.output())
                raise
            finally:
                browser.close()
                if other is not None:
                    other.close()
    finally:
        stop.set()
        servo.stop.set()
        mover.join(5)
        servo.thread.join(5)
    assert console.proc.poll() is None, console.output()
    out = console.output()
    assert "Traceback" not in out, out
    entries = [(e.command, e.outcome) for e in audit.messages]
    assert ("take control", "control") in entries and ("servo estop", "done") in entries, entries
    assert ("servo resume", "refused") in entries, entries
    assert any(e.operator != "-" and e.command == "say" and e.outcome == "done" for e in audit.messages), entries
