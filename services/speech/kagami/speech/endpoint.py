"""Voice-activity endpointing: where an utterance starts and ends in a stream of audio frames.

Pure state machine over per-frame speech / non-speech decisions (the frame classifier is the
recognizer's VAD, :class:`kagami.speech.recognizer.Vad`). An utterance starts after
``start_s`` of consecutive speech (the ``preroll_s`` before it is handed over too, so the first
phone is not cut) and ends after ``end_silence_s`` of non-speech. One longer than
``max_utterance_s`` is cut ("too_long") and the rest of that speech is ignored until the next
silence, so a monologue costs bounded memory and never becomes a command. Memory: the pre-roll
ring only; frames are passed on, never stored.
"""

from __future__ import annotations

from collections import deque
from dataclasses import dataclass, field
from typing import Literal

EndReason = Literal["silence", "too_long", "stream_end", "gap"]


@dataclass(frozen=True)
class EndpointConfig:
    vad_mode: int = field(default=3, metadata={"help": "voice-activity aggressiveness 0 (loose) .. 3 (strict)"})
    start_s: float = field(default=0.09, metadata={"help": "speech this long starts an utterance, seconds"})
    end_silence_s: float = field(default=0.21, metadata={"help": "non-speech this long ends an utterance, seconds"})
    preroll_s: float = field(default=0.3, metadata={"help": "audio before the detected start handed to the recognizer, seconds"})
    max_utterance_s: float = field(default=8.0, metadata={"help": "an utterance longer than this is rejected (too long), seconds"})

    def check(self) -> None:
        if not 0 <= self.vad_mode <= 3:
            raise ValueError(f"--vad-mode must be 0..3, got {self.vad_mode}")
        if not (self.start_s > 0 and self.end_silence_s > 0 and self.preroll_s >= 0 and self.max_utterance_s > 0):
            raise ValueError("--start-s, --end-silence-s, --max-utterance-s must be > 0 and --preroll-s >= 0")


@dataclass(frozen=True)
class Start:
    """An utterance began: ``frames`` is the pre-roll (including the frames that started it)."""

    frames: tuple[bytes, ...]
    at_s: float
    """Stream time of the first pre-roll frame, seconds."""


@dataclass(frozen=True)
class Audio:
    frame: bytes


@dataclass(frozen=True)
class End:
    reason: EndReason
    at_s: float
    """Stream time where the speech stopped (the start of the trailing silence), seconds."""
    speech_s: float
    """Duration of the utterance from its first speech frame to ``at_s``, seconds."""


Event = Start | Audio | End


class Endpointer:
    """Cuts a frame stream into utterances (one frame = ``frame_s`` seconds)."""

    def __init__(self, cfg: EndpointConfig, frame_s: float) -> None:
        cfg.check()
        self.cfg = cfg
        self.frame_s = frame_s
        self._start_n = max(1, round(cfg.start_s / frame_s))
        self._end_n = max(1, round(cfg.end_silence_s / frame_s))
        self._max_n = max(1, round(cfg.max_utterance_s / frame_s))
        self._ring: deque[bytes] = deque(maxlen=max(self._start_n, round(cfg.preroll_s / frame_s) + self._start_n))
        self.state: Literal["idle", "speech", "overlong"] = "idle"
        self._run = 0  # consecutive speech frames (idle) or non-speech frames (speech, overlong)
        self._frames = 0  # frames of the current utterance
        self._t = 0  # frames seen
        self._speech_from = 0  # frame index of the utterance's first speech frame

    def push(self, frame: bytes, is_speech: bool) -> list[Event]:
        """The events one frame causes."""
        self._t += 1
        if self.state == "idle":
            self._ring.append(frame)
            self._run = self._run + 1 if is_speech else 0
            if self._run < self._start_n:
                return []
            self.state, self._frames, self._run = "speech", len(self._ring), 0
            self._speech_from = self._t - self._start_n
            frames = tuple(self._ring)
            self._ring.clear()
            return [Start(frames, (self._t - len(frames)) * self.frame_s)]
        self._run = 0 if is_speech else self._run + 1
        if self.state == "overlong":
            if self._run >= self._end_n:
                self.state, self._run = "idle", 0
            return []
        self._frames += 1
        if self._run >= self._end_n:
            return [Audio(frame), self._end("silence", self._t - self._run)]
        if self._frames >= self._max_n:
            end = self._end("too_long", self._t)
            self.state = "overlong"
            return [end]
        return [Audio(frame)]

    def flush(self, reason: EndReason) -> list[End]:
        """End the utterance in progress (the stream ended or lost chunks); back to idle."""
        self._ring.clear()
        was = self.state
        self.state, self._run = "idle", 0
        return [self._end(reason, self._t)] if was == "speech" else []

    def _end(self, reason: EndReason, at_frame: int) -> End:
        self.state = "idle"
        self._run = 0
        return End(reason, at_frame * self.frame_s, (at_frame - self._speech_from) * self.frame_s)
