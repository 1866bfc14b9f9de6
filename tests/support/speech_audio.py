"""Spoken test commands made here, never recorded: Debian's espeak-ng speaks a text (several voices
and speeds), sox converts it to 16 kHz mono int16 with leading / trailing silence, and white
noise from sox is mixed in at a chosen SNR. Tests skip where the tools are missing."""

from __future__ import annotations

import shutil
import subprocess
from dataclasses import dataclass
from pathlib import Path

import numpy as np

RATE = 16000
VOICES = ("en-us+klatt", "en-us+klatt2", "en-us+klatt3", "en-gb+klatt4")
SPEEDS = (140, 170)
MISSING = [t for t in ("espeak-ng", "sox") if shutil.which(t) is None]
SKIP_REASON = f"speech audio tests need Debian's {' and '.join(MISSING)} (apt-get install espeak-ng sox)"


@dataclass(frozen=True)
class Spoken:
    text: str
    pcm: bytes
    speech_end_sample: int
    """Index just after the last speech sample (where the operator stopped talking)."""

    @property
    def seconds(self) -> float:
        return len(self.pcm) / 2 / RATE


def synthesize(text: str, folder: Path, voice: str = VOICES[0], speed: int = 150, *, lead_s: float = 0.4,
               tail_s: float = 0.6) -> Spoken:
    """``text`` spoken by espeak-ng, as 16 kHz mono int16 with silence around it."""
    raw, out = folder / "espeak.wav", folder / "spoken.wav"
    subprocess.run(["espeak-ng", "-v", voice, "-s", str(speed), "-w", str(raw), text], check=True,
                   capture_output=True)
    subprocess.run(["sox", "-q", str(raw), "-r", str(RATE), "-c", "1", "-b", "16", str(out), "pad", str(lead_s),
                    str(tail_s)], check=True, capture_output=True)
    pcm = read_wav_pcm(out)
    x = np.frombuffer(pcm, "<i2")
    loud = np.flatnonzero(np.abs(x.astype(np.int32)) > 300)
    return Spoken(text, pcm, int(loud[-1]) + 1 if loud.size else 0)


def read_wav_pcm(path: Path) -> bytes:
    import wave
    with wave.open(str(path), "rb") as w:
        return w.readframes(w.getnframes())


def white_noise(folder: Path, seconds: float, seed: int = 1) -> np.ndarray:
    """White noise made by sox (``synth whitenoise``), float samples."""
    out = folder / "noise.wav"
    subprocess.run(["sox", "-q", "-R", "-n", "-r", str(RATE), "-c", "1", "-b", "16", str(out), "synth",
                    f"{seconds:.3f}", "whitenoise", "vol", "0.3"], check=True, capture_output=True)
    noise = np.frombuffer(read_wav_pcm(out), "<i2").astype(np.float64)
    return np.roll(noise, seed * 997)


def with_noise(s: Spoken, snr_db: float, folder: Path, seed: int = 1) -> Spoken:
    """``s`` with sox white noise mixed in at ``snr_db`` (signal power over the speech samples)."""
    x = np.frombuffer(s.pcm, "<i2").astype(np.float64)
    speech = x[np.abs(x) > 300]
    p_signal = float(np.mean(speech ** 2)) if speech.size else 1.0
    noise = white_noise(folder, len(x) / RATE + 0.01, seed)[:len(x)]
    noise *= np.sqrt(p_signal / 10 ** (snr_db / 10) / float(np.mean(noise ** 2)))
    y = np.clip(np.round(x + noise), -32768, 32767).astype("<i2")
    return Spoken(s.text, y.tobytes(), s.speech_end_sample)


def write_wav(path: Path, pcm: bytes) -> Path:
    import wave
    with wave.open(str(path), "wb") as w:
        w.setnchannels(1)
        w.setsampwidth(2)
        w.setframerate(RATE)
        w.writeframes(pcm)
    return path


OUT_OF_GRAMMAR = (
    "what time is it", "the weather is nice today", "open the door please", "turn on the lights",
    "move the left foot up", "bring me a cup of coffee", "how are you doing", "the meeting starts at noon",
    "tell me a story", "where is the kitchen", "play some music", "i like green apples",
)
