"""A heard utterance -> the same parse a typed one gets, or a rejection (paper Section V).

Recognized words go through the typed-text parser unchanged. Below ``min_confidence``, or when
nothing usable was heard (too long, clipped, broken by lost audio), the result is a rejection
"did not catch that" with the closest phrasings: a motion is never guessed from doubtful audio.
The context only moves on an accepted command.
"""

from __future__ import annotations

from kagami.protocol import RejectionSpec

from .context import Context
from .grammar import Grammar
from .listener import Heard
from .parser import Parse, parse
from .suggest import closest_phrasings
from .tokens import tokenize

_WHY = {
    "too_long": "speech longer than the utterance limit (say one command at a time)",
    "gap": "audio chunks were lost or out of order while speaking",
    "clipped": "the audio is clipped (too loud: lower the microphone gain)",
}


def did_not_catch(text: str, why: str, g: Grammar, ctx: Context) -> Parse:
    reason = f"did not catch that: {why}"
    spec = RejectionSpec(reason=reason[:500], suggestions=closest_phrasings(tokenize(text), g))
    return Parse(spec, f"rejected spoken {text[:200]!r}: {reason}"[:500], ctx)


def parse_heard(heard: Heard, g: Grammar, ctx: Context, max_step_m: float, min_confidence: float) -> Parse:
    """The parse of one heard utterance in context."""
    r = heard.recognition
    if heard.outcome != "heard" or r is None:
        return did_not_catch("", _WHY.get(heard.outcome, heard.outcome), g, ctx)
    if not r.text:
        return did_not_catch("", "no words of the grammar were recognized", g, ctx)
    if r.confidence < min_confidence:
        return did_not_catch(r.text, f"heard {r.text!r} with confidence {r.confidence:.2f} "
                                     f"(below {min_confidence:.2f})", g, ctx)
    return parse(r.text, g, ctx, max_step_m)
