"""Typed command history: each command the operator sends, and the speech service's parse of it.

A typed command becomes an ``Utterance``; the speech service answers with a ``SpeechCommand``
(paper Sec. V: a grammar maps the text to a hand command, a task nudge Δp, stop/resume, or a
rejection). The reply is matched to its entry by the header origin (the speech service passes the
utterance's trace as origin) or, failing that, by identical text to the oldest pending entry.
Replies to utterances from elsewhere (``kagami say``, another console) are listed too, and so are
spoken commands (``SpeechCommand.spoken``: recognized from ``speech/audio``), in the same history,
marked as spoken with the recognizer's confidence (:func:`source_label`). A spoken reply never
takes over a typed entry of the same text: it is matched by origin only.
"""

from __future__ import annotations

from dataclasses import dataclass, field, replace
from typing import Literal

from kagami.protocol import RejectionSpec, SpeechCommand, Trace

EntryStatus = Literal["sent", "parsed", "rejected", "no reply"]

MAX_TEXT = 500
"""Utterance.text limit of the protocol."""


@dataclass(frozen=True)
class Entry:
    """One command and what became of it."""

    id: int
    text: str
    sent_at: float
    status: EntryStatus = "sent"
    describe: str = ""
    kind: str = ""
    reason: str = ""
    suggestions: tuple[str, ...] = ()
    origin: tuple[str, int] | None = None
    """(source, seq) of the Utterance header this entry published."""
    external: bool = False
    """True when the utterance did not come from this console."""
    spoken: bool = False
    """True when the command was recognized from speech (``SpeechCommand.spoken``)."""
    confidence: float | None = None
    """The recognizer's confidence of a spoken command, 0..1."""


def normalize(text: str) -> str:
    return " ".join(text.split())


def validate_text(text: str) -> str:
    """The text to send, whitespace-normalized; ValueError when empty or too long."""
    clean = normalize(text)
    if not clean:
        raise ValueError("the command box was empty when Send arrived: type a command (e.g. 'open left hand') "
                         "and press Send again")
    if len(clean) > MAX_TEXT:
        raise ValueError(f"command too long ({len(clean)} characters, at most {MAX_TEXT})")
    return clean


def source_label(e: Entry) -> str:
    """Where a history entry came from, for the operator: "" for this console's typed commands,
    "spoken, confidence 0.87" for recognized speech, "other tool" for text typed elsewhere."""
    if e.spoken:
        return "spoken" if e.confidence is None else f"spoken, confidence {e.confidence:.2f}"
    return "other tool" if e.external else ""


def _with_reply(entry: Entry, msg: SpeechCommand) -> Entry:
    cmd = msg.command
    if msg.spoken:
        entry = replace(entry, spoken=True, confidence=min(1.0, max(0.0, msg.confidence)))
    if isinstance(cmd, RejectionSpec):
        return replace(entry, status="rejected", kind="reject", reason=cmd.reason,
                       suggestions=tuple(cmd.suggestions), describe=msg.describe)
    kind = type(cmd).__struct_config__.tag or type(cmd).__name__
    return replace(entry, status="parsed", kind=str(kind), describe=msg.describe or str(kind))


@dataclass
class CommandHistory:
    """Newest-last list of entries, bounded to ``limit``."""

    reply_timeout_s: float = 3.0
    limit: int = 50
    entries: list[Entry] = field(default_factory=list)
    _next_id: int = 0

    def add(self, text: str, now: float, origin: Trace | None = None) -> Entry:
        entry = Entry(id=self._next_id, text=normalize(text), sent_at=now,
                      origin=(origin.source, origin.seq) if origin is not None else None)
        self._next_id += 1
        self.entries.append(entry)
        del self.entries[:-self.limit]
        return entry

    def _index_for(self, msg: SpeechCommand) -> int | None:
        origin = msg.header.origin
        if origin is not None:
            for i, e in enumerate(self.entries):
                if e.origin == (origin.source, origin.seq):
                    return i
        if msg.spoken:
            return None  # a spoken command is its own entry, never a typed one of the same text
        text = normalize(msg.text)
        for i, e in enumerate(self.entries):
            if e.status in ("sent", "no reply") and e.text == text and not e.external:
                return i
        return None

    def on_reply(self, msg: SpeechCommand, now: float) -> Entry:
        """Record a SpeechCommand; returns the updated (or new, external) entry."""
        i = self._index_for(msg)
        if i is None:
            text = normalize(msg.text) or ("(nothing recognized)" if msg.spoken else "")
            entry = Entry(id=self._next_id, text=text, sent_at=now, external=True)
            self._next_id += 1
            entry = _with_reply(entry, msg)
            self.entries.append(entry)
            del self.entries[:-self.limit]
            return entry
        self.entries[i] = _with_reply(self.entries[i], msg)
        return self.entries[i]

    def expire(self, now: float) -> None:
        """Mark entries without a reply after ``reply_timeout_s`` as ``no reply``."""
        for i, e in enumerate(self.entries):
            if e.status == "sent" and now - e.sent_at > self.reply_timeout_s:
                self.entries[i] = replace(e, status="no reply")

    def newest_first(self) -> list[Entry]:
        return list(reversed(self.entries))
