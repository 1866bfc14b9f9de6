"""``kagami hear FILE.wav`` (offline: a WAV file through the recognizer and the parser, the twin of
``kagami say``) and ``kagami listen`` (the microphone, or a WAV file, onto ``speech/audio``)."""

from __future__ import annotations

import argparse
import json
import sys
import threading
import time
from collections.abc import Sequence

from kagami.protocol import AudioChunk, RejectionSpec, SpeechCommand, msgspec
from kagami.runtime.tool import tool_node, tool_parser

from .context import Context
from .endpoint import EndpointConfig
from .grammar import DEFAULT_GRAMMAR, GrammarError, load_grammar
from .listener import Listener
from .recognizer import Recognizer, Vad
from .spoken import parse_heard
from .wavfile import CHUNK_SAMPLES, WavError, chunks, read_pcm

EXIT_USAGE = 2


def hear_main(argv: Sequence[str]) -> int:
    parser = argparse.ArgumentParser(prog="kagami hear", description="Recognize the spoken commands of a 16 kHz "
                                     "mono WAV file and print each parse as JSON (offline; no bus).")
    parser.add_argument("wav", help="16 kHz mono 16-bit PCM WAV file")
    parser.add_argument("--grammar", default="", help="grammar file (default: the shipped grammar.toml)")
    parser.add_argument("--min-confidence", type=float, default=0.5, help="reject below this confidence")
    args = parser.parse_args(list(argv))
    try:
        pcm = read_pcm(args.wav)
        grammar = load_grammar(args.grammar or DEFAULT_GRAMMAR)
    except (WavError, GrammarError) as exc:
        print(f"kagami hear: {exc}", file=sys.stderr)
        return EXIT_USAGE
    endpoint = EndpointConfig()
    listener = Listener(Recognizer(grammar), Vad(endpoint.vad_mode), endpoint)
    ctx, last, latency_ms = Context(), None, 0.0
    for start, samples, end in chunks(pcm):
        t0 = time.perf_counter()
        for heard in listener.push(args.wav, start, samples, end):
            result = parse_heard(heard, grammar, ctx, grammar.max_step_m, args.min_confidence)
            latency_ms = (time.perf_counter() - t0) * 1000
            ctx = result.context
            r = heard.recognition
            last = (r.text if r else "", result, r.confidence if r else 0.0)
            print(json.dumps({"text": last[0], "command": msgspec.to_builtins(result.spec), "describe": result.describe,
                              "confidence": round(last[2], 3), "start_s": round(heard.start_s, 3),
                              "end_s": round(heard.end_s, 3)}))
    if last is None:
        print(json.dumps({"text": "", "command": None, "describe": "no speech heard"}))
        last = ("", None, 0.0)
    kind = last[1].spec.__struct_config__.tag if last[1] is not None else "none"
    text = last[0].replace('"', "'")
    print(f'BENCH hear text="{text}" command={kind} confidence={last[2]:.3f} latency_ms={latency_ms:.1f}')
    return 0 if last[1] is not None and not isinstance(last[1].spec, RejectionSpec) else 4


def _no_device(why: str) -> int:
    print(f"kagami listen: no microphone: {why} (use --wav FILE to send a recording instead)", file=sys.stderr)
    return EXIT_USAGE


def listen_main(argv: Sequence[str]) -> int:
    parser = tool_parser("listen", "Send microphone audio (or a WAV file) to the speech service as AudioChunk "
                                   "messages on speech/audio, and print the spoken commands it hears.")
    parser.add_argument("--wav", default="", help="send this 16 kHz mono WAV file (in real time) instead of the microphone")
    parser.add_argument("--device", default=None, help="PortAudio input device (name or index; default: the system's)")
    parser.add_argument("--seconds", type=float, default=0.0, help="stop after this long (0: until Ctrl-C)")
    parser.add_argument("--chunk-ms", type=int, default=20, help="chunk length, milliseconds")
    args = parser.parse_args(list(argv))
    chunk = max(1, min(16000, args.chunk_ms * 16))
    pcm = b""
    if args.wav:
        try:
            pcm = read_pcm(args.wav)
        except WavError as exc:
            print(f"kagami listen: {exc}", file=sys.stderr)
            return EXIT_USAGE
    else:
        try:
            import sounddevice  # noqa: PLC0415 - PortAudio is loaded only for the microphone
            sounddevice.check_input_settings(device=args.device, channels=1, samplerate=16000, dtype="int16")
        except OSError as exc:
            return _no_device(f"PortAudio is not available ({exc}); install libportaudio2")
        except Exception as exc:  # noqa: BLE001 - sounddevice raises PortAudioError / ValueError
            return _no_device(str(exc) or type(exc).__name__)
    node = tool_node(args, "listen")
    try:
        pub = node.publisher("speech/audio", AudioChunk)
        node.subscribe("speech/command", SpeechCommand,
                       lambda c: print(json.dumps(msgspec.to_builtins(c))) if c.spoken else None)
        if not pub.wait_matched(3.0):
            print(f"kagami listen: no speech service is listening on {pub.key} (is the stack running?)",
                  file=sys.stderr)
            return 1
        stream = args.wav.rsplit("/", 1)[-1][:128] if args.wav else "microphone"
        if args.wav:
            send_wav(pub, pcm, stream, chunk)
            time.sleep(1.0)  # the last command
            return 0
        return _send_microphone(pub, args, chunk, node.stop)
    finally:
        node.close()


def send_wav(pub, pcm: bytes, stream: str, chunk_samples: int = CHUNK_SAMPLES, *, realtime: bool = True,
             on_put=None) -> None:
    """Publish ``pcm`` as chunks at the pace of real audio (``on_put(start_sample, t)`` after each)."""
    t0 = time.monotonic()
    for start, samples, end in chunks(pcm, chunk_samples):
        if realtime:
            delay = t0 + (start + len(samples) // 2) / 16000 - time.monotonic()
            if delay > 0:
                time.sleep(delay)
        pub.put(AudioChunk(header=pub.header(), sample_rate=16000, start_sample=start, samples=samples,
                           stream=stream, end=end))
        if on_put is not None:
            on_put(start + len(samples) // 2, time.monotonic())


def _send_microphone(pub, args, chunk: int, stop: threading.Event) -> int:
    import sounddevice  # noqa: PLC0415

    sent = [0]

    def on_audio(data, frames, _time, status) -> None:  # PortAudio thread
        pub.put(AudioChunk(header=pub.header(), sample_rate=16000, start_sample=sent[0], samples=bytes(data)))
        sent[0] += frames

    try:
        with sounddevice.RawInputStream(samplerate=16000, channels=1, dtype="int16", blocksize=chunk,
                                        device=args.device, callback=on_audio):
            print("kagami listen: listening (Ctrl-C to stop)", file=sys.stderr)
            stop.wait(args.seconds or None)
    except KeyboardInterrupt:
        pass
    except Exception as exc:  # noqa: BLE001 - the device went away
        return _no_device(str(exc))
    return 0
