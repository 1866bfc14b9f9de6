"""From audio chunks to heard utterances: chunk buffering, framing, voice activity, endpointing
and recognition of one audio stream at a time (paper Section V). No Zenoh: the service hands it
decoded ``AudioChunk`` fields; ``kagami hear`` hands it a WAV file's chunks.

Bounded memory: a chunk is cut into 30 ms frames at once (a partial frame, < 960 bytes, waits for
the next chunk); frames go to the endpointer (its pre-roll ring is the only audio kept) and, inside
an utterance, straight into the recognizer, whose search is bounded by ``max_utterance_s``.
A chunk whose ``start_sample`` does not continue its stream (lost, duplicated or reordered
chunks) ends the utterance in progress (``gap``: rejected, never decoded from broken audio); a
chunk of another stream restarts the state for that stream.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Literal

from .endpoint import Audio, End, Endpointer, EndpointConfig, Start
from .recognizer import FRAME_BYTES, FRAME_S, Recognition, Recognizer

CLIP_LEVEL = 32000
"""|sample| at or above this is counted as clipped."""
MAX_CLIPPED = 0.02
"""An utterance with more than this fraction of clipped samples is rejected (too loud)."""

Outcome = Literal["heard", "too_long", "gap", "clipped"]


@dataclass(frozen=True)
class Heard:
    """One utterance of a stream: what was recognized, or why nothing was."""

    outcome: Outcome
    stream: str
    start_s: float
    end_s: float
    """Stream time where the speech stopped, seconds."""
    recognition: Recognition | None = None


@dataclass
class Counters:
    chunks: int = 0
    audio_samples: int = 0
    gaps: int = 0
    stream_switches: int = 0
    utterances: int = 0
    too_long: int = 0
    clipped: int = 0


def clipped_samples(frame: bytes) -> int:
    """How many int16 samples of ``frame`` are at full scale (|x| >= CLIP_LEVEL)."""
    view = memoryview(frame).cast("h")
    return sum(1 for v in view if v >= CLIP_LEVEL or v <= -CLIP_LEVEL)


class Listener:
    """Chunks of one stream in, :class:`Heard` utterances out."""

    def __init__(self, recognizer: Recognizer, vad, endpoint: EndpointConfig) -> None:
        self.recognizer = recognizer
        self.vad = vad
        self.endpointer = Endpointer(endpoint, FRAME_S)
        self.counters = Counters()
        self.stream: str | None = None
        self._next = 0
        self._partial = b""
        self._start_s = 0.0
        self._clipped = 0
        self._samples = 0

    def push(self, stream: str, start_sample: int, samples: bytes, end: bool = False) -> list[Heard]:
        """Take one chunk (int16 mono 16 kHz); the utterances it completed."""
        c = self.counters
        c.chunks += 1
        c.audio_samples += len(samples) // 2
        out: list[Heard] = []
        if stream != self.stream:
            if self.stream is not None:
                c.stream_switches += 1
                out += self._flush("gap")
            self.stream, self._next, self._partial = stream, start_sample, b""
        elif start_sample != self._next:
            c.gaps += 1
            out += self._flush("gap")
            self._partial = b""
        self._next = start_sample + len(samples) // 2
        data = self._partial + samples
        whole = len(data) - len(data) % FRAME_BYTES
        self._partial = data[whole:]
        for i in range(0, whole, FRAME_BYTES):
            out += self._frame(data[i:i + FRAME_BYTES])
        if end:
            out += self._flush("stream_end")
            self.stream, self._partial = None, b""
        return out

    def _frame(self, frame: bytes) -> list[Heard]:
        out: list[Heard] = []
        for ev in self.endpointer.push(frame, self.vad(frame)):
            if isinstance(ev, Start):
                self._start_s, self._clipped, self._samples = ev.at_s, 0, 0
                for f in ev.frames:
                    self._count_clip(f)
                self.recognizer.start(ev.frames)
            elif isinstance(ev, Audio):
                self._count_clip(ev.frame)
                self.recognizer.feed(ev.frame)
            else:
                out.append(self._end(ev))
        return out

    def _count_clip(self, frame: bytes) -> None:
        self._clipped += clipped_samples(frame)
        self._samples += len(frame) // 2

    def _flush(self, reason: Literal["gap", "stream_end"]) -> list[Heard]:
        return [self._end(ev) for ev in self.endpointer.flush(reason)]

    def _end(self, ev: End) -> Heard:
        c = self.counters
        stream = self.stream or ""
        if ev.reason in ("too_long", "gap"):
            self.recognizer.cancel()
            if ev.reason == "too_long":
                c.too_long += 1
            return Heard(ev.reason, stream, self._start_s, ev.at_s)
        if self._clipped > MAX_CLIPPED * max(1, self._samples):
            self.recognizer.cancel()
            c.clipped += 1
            return Heard("clipped", stream, self._start_s, ev.at_s)
        c.utterances += 1
        return Heard("heard", stream, self._start_s, ev.at_s, self.recognizer.finish())
