"""The README's "drive it from your own tool" snippet works as printed: run for real against a
speech and a servo service on a test bus (only the endpoint is replaced), its subscriber prints the
servo's modes and its utterance reaches the speech service, which commands the left hand."""

from __future__ import annotations

import re
import subprocess
import sys

from kagami.protocol import HandCommand
from support.harness import REPO_ROOT

README = REPO_ROOT / "README.md"
ENDPOINT = "tcp/127.0.0.1:7447"


def _snippet() -> str:
    text = README.read_text()
    section = text.split("## Drive it from your own tool", 1)[1].split("\n## ", 1)[0]
    blocks = re.findall(r"```python\n(.*?)```", section, re.S)
    assert len(blocks) == 1, "the section should hold exactly one python block"
    assert ENDPOINT in blocks[0]
    return blocks[0]


def test_own_tool_snippet_runs_against_the_stack(bus, start_service):
    start_service("speech")
    start_service("servo")
    hands = bus.collect("hands/command", HandCommand)
    code = _snippet().replace(ENDPOINT, bus.endpoint)
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=60)
    assert out.returncode == 0, out.stderr
    modes = out.stdout.split()
    assert modes and set(modes) <= {"tracking", "floating", "halted", "estop"}, out.stdout
    cmd = hands.wait_for(lambda m: m.side == "left", timeout=10)
    assert cmd.action == "open"
