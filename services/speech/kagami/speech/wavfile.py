"""WAV files as audio for the recognizer: 16 kHz mono signed 16-bit PCM only (anything else is a
clear error naming the conversion: ``sox IN.wav -r 16000 -c 1 -b 16 OUT.wav``), cut into
``AudioChunk``-sized pieces."""

from __future__ import annotations

import wave
from collections.abc import Iterator
from pathlib import Path

from kagami.protocol import AUDIO_SAMPLE_RATE

CHUNK_SAMPLES = 320
"""Default chunk: 20 ms at 16 kHz (what a microphone source sends)."""


class WavError(ValueError):
    """A WAV file the recognizer cannot take."""


def read_pcm(path: Path | str) -> bytes:
    """The samples of a 16 kHz mono int16 WAV file."""
    path = Path(path)
    try:
        with wave.open(str(path), "rb") as w:
            rate, channels, width = w.getframerate(), w.getnchannels(), w.getsampwidth()
            if (rate, channels, width) != (AUDIO_SAMPLE_RATE, 1, 2):
                raise WavError(f"{path.name}: {rate} Hz, {channels} channel(s), {8 * width}-bit; the recognizer takes "
                               f"{AUDIO_SAMPLE_RATE} Hz mono 16-bit PCM: convert with "
                               f"`sox {path.name} -r {AUDIO_SAMPLE_RATE} -c 1 -b 16 out.wav`")
            return w.readframes(w.getnframes())
    except (OSError, EOFError, wave.Error) as exc:
        raise WavError(f"cannot read {path}: {exc}") from None


def chunks(pcm: bytes, chunk_samples: int = CHUNK_SAMPLES) -> Iterator[tuple[int, bytes, bool]]:
    """(start sample, samples, is last) of consecutive chunks of ``pcm``; the last may be shorter."""
    step = 2 * chunk_samples
    n = len(pcm) - len(pcm) % 2
    if n == 0:
        yield 0, b"", True
        return
    for i in range(0, n, step):
        yield i // 2, pcm[i:min(i + step, n)], i + step >= n
