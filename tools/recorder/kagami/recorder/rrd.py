"""Read the raw human-stream payloads back out of a recording written by ``kagami record``."""

from __future__ import annotations

from pathlib import Path

import pyarrow as pa
from rerun.chunk import RrdReader

from .scene import REPLAYABLE, raw_entity

_TEXT = "TextDocument:text"


def read_raw(path: Path) -> list[tuple[int, str, bytes]]:
    """``(wall-clock ns, key suffix, JSON payload)`` of every raw message, in time order."""
    wanted = {"/" + raw_entity(s): s for s in REPLAYABLE}
    events: list[tuple[int, str, bytes]] = []
    for chunk in RrdReader(path).stream().to_chunks():
        suffix = wanted.get(chunk.entity_path)
        if suffix is None or chunk.is_static:
            continue
        batch = chunk.to_record_batch()
        if "time" not in batch.schema.names or _TEXT not in batch.schema.names:
            continue
        times = batch.column("time").cast(pa.int64()).to_pylist()
        texts = batch.column(_TEXT).to_pylist()
        for t, text in zip(times, texts):
            if t is None or not text:
                continue
            value = text[0] if isinstance(text, list) else text
            events.append((int(t), suffix, value.encode()))
    events.sort(key=lambda e: e[0])
    return events
