"""Spoken commands: recognition accuracy (clean, 20 dB and 10 dB SNR), false accepts of
out-of-grammar speech, end-of-speech -> SpeechCommand latency on a real Zenoh bus, and the
recognizer's real-time factor on one core (paper Section V; issue 16).

Test audio is made here, never recorded: every accepted phrasing of the phrasing table
(``tests/speech/test_speech_phrases.py``), said in its spoken form (digits as words) by Debian's
``espeak-ng`` in several voices and speeds, the same with ``sox`` white noise at 20 and 10 dB SNR,
and out-of-grammar sentences (``tests/support/speech_audio.py``).

- accuracy: the commands accepted from the utterance's audio are exactly the typed phrasing's
  parse (in the same context: "again" after its earlier commands); anything else (a rejection, a
  different command, two commands) is an error;
- false accepts: out-of-grammar sentences that became any accepted command (motion or not);
- latency: a real ``kagami.speech`` process on an isolated loopback bus; chunks of 20 ms are
  published at the pace of real audio; from the moment the speech ended in that stream to the
  ``SpeechCommand`` arriving at the bench's subscriber;
- rtf: recognizer CPU time (its thread) / audio time, in this process, one thread.

By default a fixed random subsample runs (within about 60 s on an idle 2-core machine);
``--full`` runs every phrasing x voice x speed x noise level.

    .venv/bin/python bench/speech_audio.py [--full] [--min-confidence 0.5]

Last line: ``BENCH speech-audio accuracy_pct=... accuracy_10db_pct=... false_accept_pct=...
latency_ms_p50=... rtf=...``.
"""

from __future__ import annotations

import argparse
import os
import importlib.util
import random
import sys
import tempfile
import threading
import time
import zlib
from dataclasses import dataclass, field, replace
from pathlib import Path

import numpy as np

from kagami.protocol import AudioChunk, NudgeSpec, RejectionSpec, SpeechCommand
from kagami.speech.context import Context
from kagami.speech.endpoint import EndpointConfig
from kagami.speech.grammar import Grammar, load_grammar
from kagami.speech.jsgf import spoken_form
from kagami.speech.listener import Heard, Listener
from kagami.speech.parser import parse, readings
from kagami.speech.recognizer import Recognizer, RecognizerConfig, Vad
from kagami.speech.spoken import parse_heard
from kagami.speech.wavfile import chunks

TESTS = Path(__file__).resolve().parents[1] / "tests"
sys.path.insert(0, str(TESTS))  # the test support package
from support.harness import ServiceProcess, TestBus  # noqa: E402
from support.speech_audio import MISSING, OUT_OF_GRAMMAR, SKIP_REASON, SPEEDS, VOICES, Spoken, synthesize, with_noise  # noqa: E402


def _phrasing_table() -> list[tuple[tuple[str, ...], str, object]]:
    """The accepted rows of the phrasing table (loaded by path: ``bench/speech.py`` shadows ``speech``)."""
    spec = importlib.util.spec_from_file_location("phrasing_table", TESTS / "speech" / "test_speech_phrases.py")
    assert spec is not None and spec.loader is not None
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return list(module.ACCEPTED)


ACCEPTED = _phrasing_table()
NOISE_LEVELS = (None, 20.0, 10.0)
"""Clean, then SNR in dB."""


@dataclass(frozen=True)
class Item:
    said: str
    """The spoken form (what espeak-ng says)."""
    before: tuple[str, ...]
    voice: str
    speed: int
    snr_db: float | None
    expected: object | None
    """The typed phrasing's parse in context; None: out-of-grammar (must be rejected)."""


def items(g: Grammar) -> list[Item]:
    """Every phrasing x voice x speed x noise level, and every out-of-grammar sentence x voice x speed x noise."""
    out: list[Item] = []
    for before, text, _ in ACCEPTED:
        said = spoken_form(text, g)
        if not readings(tuple(said.split()), g):
            continue  # typed only (a safety keyword outside the grammar): speech says the stop rule itself
        ctx = Context()
        for b in before:
            ctx = parse(b, g, ctx).context
        expected = parse(text, g, ctx).spec
        out += [Item(said, before, v, s, n, expected) for v in VOICES for s in SPEEDS for n in NOISE_LEVELS]
    out += [Item(t, (), v, s, n, None) for t in OUT_OF_GRAMMAR for v in VOICES for s in SPEEDS for n in NOISE_LEVELS]
    return out


def subsample(all_items: list[Item], per_level: int, oog: int, seed: int) -> list[Item]:
    rng = random.Random(seed)
    picked: list[Item] = []
    for level in NOISE_LEVELS:
        group = [i for i in all_items if i.snr_db == level and i.expected is not None]
        picked += rng.sample(group, min(per_level, len(group)))
    group = [i for i in all_items if i.expected is None]
    return picked + rng.sample(group, min(oog, len(group)))


def same(a: object, b: object) -> bool:
    if isinstance(a, NudgeSpec) and isinstance(b, NudgeSpec):
        return a.descriptor == b.descriptor and bool(np.allclose(a.displacement, b.displacement, atol=1e-9))
    return a == b


class Synth:
    """espeak-ng + sox audio of one item (clean audio cached per voice/speed/text)."""

    def __init__(self, folder: Path) -> None:
        self.folder = folder
        self._clean: dict[tuple[str, str, int], Spoken] = {}

    def __call__(self, it: Item) -> Spoken:
        key = (it.said, it.voice, it.speed)
        if key not in self._clean:
            self._clean[key] = synthesize(it.said, self.folder, it.voice, it.speed)
        s = self._clean[key]
        return s if it.snr_db is None else with_noise(s, it.snr_db, self.folder, seed=zlib.crc32(repr(key).encode()) % 97)


THRESHOLDS = (0.0, 0.1, 0.2, 0.3, 0.4, 0.5, 0.6, 0.7)
"""Confidence thresholds evaluated on the same recognitions (the sweep table)."""


@dataclass
class Tally:
    n: int = 0
    ok: dict[float, int] = field(default_factory=lambda: {t: 0 for t in THRESHOLDS})
    cpu_s: float = 0.0
    audio_s: float = 0.0


def hear_all(recognizer: Recognizer, endpoint: EndpointConfig, s: Spoken) -> list[Heard]:
    """Every utterance the listener cuts from the audio, recognized."""
    listener = Listener(recognizer, Vad(endpoint.vad_mode), endpoint)
    heard: list[Heard] = []
    for start, samples, end in chunks(s.pcm):
        heard += listener.push("bench", start, samples, end)
    return heard


def accepted_commands(heard: list[Heard], g: Grammar, before: tuple[str, ...], min_confidence: float) -> list[object]:
    """The commands accepted from the heard utterances, in the item's context."""
    ctx = Context()
    for b in before:
        ctx = parse(b, g, ctx).context
    accepted: list[object] = []
    for h in heard:
        result = parse_heard(h, g, ctx, g.max_step_m, min_confidence)
        ctx = result.context
        if not isinstance(result.spec, RejectionSpec):
            accepted.append(result.spec)
    return accepted


def correct(it: Item, accepted: list[object]) -> bool:
    if it.expected is None:
        return not accepted
    return len(accepted) == 1 and same(accepted[0], it.expected)


def accuracy_run(chosen: list[Item], g: Grammar, synth: Synth, endpoint: EndpointConfig, rcfg: RecognizerConfig,
                 min_confidence: float, verbose: bool) -> dict[object, Tally]:
    recognizer = Recognizer(g, rcfg)
    tallies: dict[object, Tally] = {level: Tally() for level in NOISE_LEVELS}
    tallies["oog"] = Tally()
    for it in chosen:
        heard = hear_all(recognizer, endpoint, synth(it))
        t = tallies["oog" if it.expected is None else it.snr_db]
        t.n += 1
        for h in heard:
            if h.recognition is not None:
                t.cpu_s += h.recognition.cpu_s
                t.audio_s += h.recognition.audio_s
        for threshold in THRESHOLDS:
            t.ok[threshold] += correct(it, accepted_commands(heard, g, it.before, threshold))
        good = correct(it, accepted_commands(heard, g, it.before, min_confidence))
        if verbose or not good:
            level = "oog" if it.expected is None else ("clean" if it.snr_db is None else f"{it.snr_db:g}dB")
            got = [(h.outcome, h.recognition.text, round(h.recognition.confidence, 2)) if h.recognition else h.outcome
                   for h in heard]
            print(f"  {'ok ' if good else 'ERR'} {level:5s} {it.voice:13s} {it.speed} {it.said!r}: {got}", flush=True)
    return tallies


def latency_run(chosen: list[Item], synth: Synth, min_confidence: float, extra: list[str]) -> list[float]:
    """End of speech -> SpeechCommand at the subscriber, ms, through a real speech process."""
    bus = TestBus()
    arrivals: list[tuple[float, SpeechCommand]] = []
    cond = threading.Condition()

    def on_command(c: SpeechCommand) -> None:
        with cond:
            arrivals.append((time.monotonic(), c))
            cond.notify_all()

    bus.node.subscribe("speech/command", SpeechCommand, on_command)
    proc = ServiceProcess(bus, "speech", ["--min-confidence", str(min_confidence), *extra])
    out: list[float] = []
    try:
        proc.wait_alive(90)
        pub = bus.publisher("speech/audio", AudioChunk)
        if not pub.wait_matched(20):
            raise RuntimeError(f"speech service never subscribed to speech/audio:\n{proc.output()}")
        time.sleep(0.5)
        for k, it in enumerate(chosen):
            s = synth(it)
            ended, end_seq = None, None
            with cond:
                n0 = len(arrivals)
            t0 = time.monotonic()
            for start, samples, last in chunks(s.pcm):
                stop = start + len(samples) // 2
                delay = t0 + stop / 16000 - time.monotonic()  # the pace of real audio
                if delay > 0:
                    time.sleep(delay)
                header = pub.header()
                pub.put(AudioChunk(header=header, sample_rate=16000, start_sample=start, samples=samples,
                                   stream=f"bench-{k}", end=last))
                if ended is None and stop >= s.speech_end_sample:
                    ended, end_seq = time.monotonic() - (stop - s.speech_end_sample) / 16000, header.seq

            def answer(c: SpeechCommand) -> bool:  # ended by a chunk at or after the end of speech
                o = c.header.origin
                return c.spoken and o is not None and o.source == header.source and o.seq >= (end_seq or 0)

            deadline = time.monotonic() + 30
            with cond:
                while not any(answer(c) for _, c in arrivals[n0:]) and time.monotonic() < deadline:
                    cond.wait(0.2)
                got = [(t, c) for t, c in arrivals[n0:] if answer(c)]
            if got and ended is not None:
                out.append((got[0][0] - ended) * 1000)
                print(f"  latency {out[-1]:6.1f} ms  {it.said!r} -> {got[0][1].text!r}", flush=True)
            else:
                print(f"  latency: no spoken command for {it.said!r}", flush=True)
            time.sleep(0.5)
    finally:
        proc.stop()
        bus.close()
    return out


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--full", action="store_true", help="every phrasing x voice x speed x noise (minutes)")
    ap.add_argument("--per-level", type=int, default=10, help="subsample: phrasings per noise level")
    ap.add_argument("--oog", type=int, default=12, help="subsample: out-of-grammar utterances")
    ap.add_argument("--latency-n", type=int, default=5, help="utterances sent through the real service")
    ap.add_argument("--seed", type=int, default=16)
    ap.add_argument("--min-confidence", type=float, default=0.5)
    ap.add_argument("--end-silence-s", type=float, default=EndpointConfig().end_silence_s)
    ap.add_argument("--verbose", action="store_true", help="print every utterance, not only the errors")
    args = ap.parse_args()
    if MISSING:
        print(f"speech-audio: {SKIP_REASON}", file=sys.stderr)
        return 2
    g = load_grammar()
    all_items = items(g)
    chosen = all_items if args.full else subsample(all_items, args.per_level, args.oog, args.seed)
    endpoint = replace(EndpointConfig(), end_silence_s=args.end_silence_s)
    t0 = time.monotonic()
    with tempfile.TemporaryDirectory(prefix="kagami-speech-audio-") as tmp:
        synth = Synth(Path(tmp))
        tallies = accuracy_run(chosen, g, synth, endpoint, RecognizerConfig(), args.min_confidence, args.verbose)
        t_acc = time.monotonic() - t0
        rng = random.Random(args.seed + 1)
        clean = [i for i in all_items if i.snr_db is None and i.expected is not None]
        lat = latency_run(rng.sample(clean, min(args.latency_n, len(clean))), synth, args.min_confidence,
                          ["--end-silence-s", str(args.end_silence_s)])
    if args.min_confidence not in THRESHOLDS:
        raise SystemExit(f"--min-confidence must be one of {THRESHOLDS}")
    pct = {k: 100.0 * t.ok[args.min_confidence] / max(1, t.n) for k, t in tallies.items()}
    cpu = sum(t.cpu_s for t in tallies.values())
    audio = sum(t.audio_s for t in tallies.values())
    n_phr = len({i.said for i in all_items if i.expected is not None})
    print(f"phrasings {n_phr} (spoken forms), voices {len(VOICES)}, speeds {SPEEDS}; "
          f"{'full' if args.full else 'subsample'} of {len(all_items)} items: {len(chosen)}; "
          f"accuracy pass {t_acc:.0f} s; load average {os.getloadavg()[0]:.1f} on {os.cpu_count()} cores "
          "(latency needs the recognizer to keep up with real time: it is only meaningful on an idle machine)")
    for k, t in tallies.items():
        name = "out-of-grammar (rejected)" if k == "oog" else ("clean" if k is None else f"{k:g} dB SNR")
        print(f"  {name:26s} {t.ok[args.min_confidence]:4d}/{t.n:<4d} {pct[k]:6.1f} %   "
              f"rtf {t.cpu_s / max(1e-9, t.audio_s):.3f}")
    print("  confidence threshold sweep (same recognitions): threshold clean% 20dB% 10dB% false_accept%")
    for th in THRESHOLDS:
        row = [100.0 * tallies[k].ok[th] / max(1, tallies[k].n) for k in (*NOISE_LEVELS, "oog")]
        print(f"    {th:.1f}  {row[0]:5.1f} {row[1]:5.1f} {row[2]:5.1f} {100 - row[3]:5.1f}")
    p50 = float(np.percentile(lat, 50)) if lat else float("nan")
    print(f"  latency end of speech -> SpeechCommand: n={len(lat)} p50={p50:.1f} ms "
          f"max={max(lat) if lat else float('nan'):.1f} ms (end-silence window {args.end_silence_s:g} s)")
    print(f"BENCH speech-audio accuracy_pct={pct[None]:.1f} accuracy_20db_pct={pct[20.0]:.1f} "
          f"accuracy_10db_pct={pct[10.0]:.1f} false_accept_pct={100 - pct['oog']:.1f} latency_ms_p50={p50:.1f} "
          f"rtf={cpu / max(1e-9, audio):.3f} n={len(chosen)}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
