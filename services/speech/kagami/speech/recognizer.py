"""The speech recognizer: PocketSphinx 5 (its PyPI wheel ships the US English acoustic model and
CMUdict, so nothing is downloaded) constrained by the JSGF grammar generated from the typed
grammar (:mod:`kagami.speech.jsgf`), fed frame by frame while the operator speaks (paper
Section V). No Zenoh here.

Confidence. A grammar-constrained search always returns *some* phrasing of the grammar, so the
hypothesis alone cannot say "that was not a command". A second search runs on the same frames
without a grammar: a free phone loop (the model's phone bigram, ``en-us-phone.lm.bin``), the
best any phone sequence explains the audio. Per speech frame, the grammar path's log score minus
the phone loop's, ``d = (ln P_grammar - ln P_phones) / frames``, is near 0 for speech the grammar
can say and falls for speech it cannot; ``coverage`` is the part of the utterance the hypothesis'
words (not silence or noise fillers) span. The confidence is
``c = coverage * min(1, exp((d - d0) / scale))``, ``d0`` and ``scale`` measured on synthesized
commands and out-of-grammar sentences (``bench/speech_audio.py``).
"""

from __future__ import annotations

import math
import os
import time
from dataclasses import dataclass, field

import pocketsphinx

from .grammar import Grammar
from .jsgf import Jsgf, generate
from .lexicon import PRONUNCIATIONS, load_lexicon

SAMPLE_RATE = 16000
FRAME_S = 0.03
"""VAD and feed frame, seconds (480 samples, 960 bytes)."""
FRAME_BYTES = int(SAMPLE_RATE * FRAME_S) * 2
_FEATURE_FRAME_S = 0.01
"""PocketSphinx's feature frame rate (100 frames/s)."""


def model_dir() -> str:
    """The US English model shipped in the pocketsphinx wheel."""
    return os.path.join(pocketsphinx.get_model_path(), "en-us")


@dataclass(frozen=True)
class RecognizerConfig:
    beam: float = field(default=1e-48, metadata={"help": "recognizer beam width (smaller: wider, slower)"})
    word_penalty: float = field(default=0.05, metadata={
        "help": "word insertion probability of the grammar search (smaller: fewer spurious words)"})
    confidence_offset: float = field(default=-0.0012, metadata={
        "help": "d0: grammar-minus-phone-loop log score per frame that still has confidence 1"})
    confidence_scale: float = field(default=0.0006, metadata={
        "help": "how fast confidence falls below d0, log score per frame"})


@dataclass(frozen=True)
class Recognition:
    """The recognized words of one utterance and how sure the recognizer is."""

    text: str
    confidence: float
    score_per_frame: float
    """d: (ln P_grammar - ln P_phone_loop) / frames."""
    coverage: float
    audio_s: float
    cpu_s: float
    """Recognition CPU time of this utterance (the recognizer's thread)."""


def confidence(d: float, coverage: float, cfg: RecognizerConfig) -> float:
    """``c = coverage * min(1, exp((d - d0) / scale))``, in [0, 1]."""
    if not math.isfinite(d):
        return 0.0
    return max(0.0, min(1.0, coverage)) * min(1.0, math.exp(min(0.0, d - cfg.confidence_offset) / cfg.confidence_scale))


class Vad:
    """Speech / non-speech of one frame (PocketSphinx's WebRTC-derived voice activity detector)."""

    def __init__(self, mode: int) -> None:
        self._vad = pocketsphinx.Vad(mode, SAMPLE_RATE, FRAME_S)
        if self._vad.frame_bytes != FRAME_BYTES:  # pragma: no cover - fixed by the library
            raise RuntimeError(f"VAD frame of {self._vad.frame_bytes} bytes, expected {FRAME_BYTES}")

    def __call__(self, frame: bytes) -> bool:
        return bool(self._vad.is_speech(frame))


class Recognizer:
    """Grammar search + phone loop over the frames of one utterance at a time."""

    def __init__(self, grammar: Grammar, cfg: RecognizerConfig = RecognizerConfig()) -> None:
        self.cfg = cfg
        model = model_dir()
        dictionary = os.path.join(model, "cmudict-en-us.dict")
        self.lexicon = load_lexicon(dictionary, PRONUNCIATIONS)
        self.jsgf: Jsgf = generate(grammar, self.lexicon.speakable)
        # bestpath off: the lattice rescoring pass it adds to hyp() cost 3-4 s of CPU per utterance
        # on this grammar (measured), more than the whole decode, for the same hypotheses
        common = dict(hmm=os.path.join(model, "en-us"), dict=dictionary, samprate=SAMPLE_RATE, loglevel="FATAL",
                      beam=cfg.beam, bestpath=False)
        self._grammar = pocketsphinx.Decoder(lm=None, wip=cfg.word_penalty, **common)
        for word, prons in self.lexicon.extra.items():
            for i, phones in enumerate(prons):
                self._grammar.add_word(word if i == 0 else f"{word}({i + 1})", phones, i == len(prons) - 1)
        self._grammar.add_jsgf_string("kagami", self.jsgf.text)
        self._grammar.activate_search("kagami")
        self._phones = pocketsphinx.Decoder(lm=None, allphone=os.path.join(model, "en-us-phone.lm.bin"), **common)
        self._frames = 0
        self._cpu = 0.0
        self.active = False

    def accepts(self, words: str) -> bool:
        """True when the grammar search can produce exactly ``words`` (space-separated)."""
        return bool(self._grammar.get_fsg().accept(words))

    def start(self, frames: tuple[bytes, ...] = ()) -> None:
        t = time.thread_time()
        if self.active:
            self._end()
        self._grammar.start_utt()
        self._phones.start_utt()
        self.active, self._frames, self._cpu = True, 0, time.thread_time() - t
        for f in frames:
            self.feed(f)

    def feed(self, frame: bytes) -> None:
        """Decode one more frame of the current utterance (int16 PCM, 16 kHz)."""
        t = time.thread_time()
        self._grammar.process_raw(frame, False, False)
        self._phones.process_raw(frame, False, False)
        self._frames += len(frame) // 2
        self._cpu += time.thread_time() - t

    def _end(self) -> None:
        self._grammar.end_utt()
        self._phones.end_utt()
        self.active = False

    def cancel(self) -> None:
        """Drop the utterance in progress (too long, a gap in the stream)."""
        if self.active:
            self._end()

    def finish(self) -> Recognition:
        """End the utterance and return what was said."""
        t = time.thread_time()
        self._end()
        hyp, phones = self._grammar.hyp(), self._phones.hyp()
        n = max(1, self._grammar.n_frames())
        text = hyp.hypstr.strip() if hyp is not None else ""
        if not text or phones is None or hyp.score <= 0 or phones.score <= 0:
            d, coverage = -math.inf, 0.0
        else:
            d = (math.log(hyp.score) - math.log(phones.score)) / n
            coverage = self._coverage(n)
        self._cpu += time.thread_time() - t
        audio_s = self._frames / SAMPLE_RATE
        return Recognition(text, confidence(d, coverage, self.cfg), d, coverage, audio_s, self._cpu)

    def _coverage(self, n: int) -> float:
        """Part of the utterance's voiced span covered by words (not silence/noise fillers)."""
        words = [s for s in self._grammar.seg() if not s.word.startswith(("<", "[")) and s.word != "<sil>"]
        if not words:
            return 0.0
        span = words[-1].end_frame + 1 - words[0].start_frame
        phone_segs = [s for s in self._phones.seg() if s.word not in ("SIL", "+NSN+", "+SPN+")]
        voiced = (phone_segs[-1].end_frame + 1 - phone_segs[0].start_frame) if phone_segs else n
        return min(1.0, span / max(1, voiced))
