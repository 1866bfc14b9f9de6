"""Why an utterance was rejected, and the closest valid phrasings (paper Section V: anything
outside the grammar is refused, never guessed into a motion)."""

from __future__ import annotations

import difflib
import re

from .grammar import Grammar
from .tokens import contains_phrase

_DIGITS = re.compile(r"^\d+(?:\.\d+)?$")


def closest_phrasings(tokens: tuple[str, ...], g: Grammar, n: int = 3) -> list[str]:
    """The ``n`` grammar examples most similar to ``tokens`` (word-level similarity ratio)."""
    scored = []
    for order, example in enumerate(g.examples()):
        ratio = difflib.SequenceMatcher(None, list(tokens), example.split()).ratio()
        scored.append((-ratio, order, example))
    scored.sort()
    return [e for _, _, e in scored[:n]]


def unknown_words(tokens: tuple[str, ...], g: Grammar) -> list[str]:
    """Words of ``tokens`` that no phrase of the grammar uses (numbers in digits are known)."""
    vocab = g.vocabulary
    seen: list[str] = []
    for t in tokens:
        if t not in vocab and not _DIGITS.match(t) and t not in seen:
            seen.append(t)
    return seen


def rejection_reason(tokens: tuple[str, ...], g: Grammar) -> str:
    """A human-readable reason why no rule matched ``tokens`` (the most specific that applies)."""
    if not tokens:
        return "empty utterance"
    unknown = unknown_words(tokens, g)
    if unknown:
        return "not in the grammar: " + ", ".join(repr(w) for w in unknown)
    words = set(tokens)
    has_number = any(_DIGITS.match(t) for t in tokens) or bool(words & (set(g.numbers.units) - {"a", "an"}))
    has_side = _says(tokens, g, "side")
    has_limb = _says(tokens, g, "limb")
    rest = _without_first(tokens, g, "side")  # "right" names a hand before it names a direction
    has_direction = _says(rest, g, "direction") or _says(rest, g, "dirverb")
    has_action = _says(tokens, g, "hand_action")
    if has_number and not _says(tokens, g, "unit"):
        return "a distance needs a unit: mm, cm, m or inches"
    if (has_limb or has_direction or has_action) and not has_side and not _says(tokens, g, "pronoun"):
        return "say which hand: left or right (or both, to open or close)"
    if (has_side or has_limb) and not has_direction and not has_action:
        return "say a direction (up, down, forward, back, left, right) or open/close"
    return "no rule of the grammar matches this word order"


def _says(tokens: tuple[str, ...], g: Grammar, category: str) -> bool:
    """True when a phrase of ``category`` occurs in ``tokens``."""
    return any(contains_phrase(tokens, p.tokens) for p in g.categories.get(category, ()))


def _without_first(tokens: tuple[str, ...], g: Grammar, category: str) -> tuple[str, ...]:
    """``tokens`` without the first occurrence of a phrase of ``category``."""
    for i in range(len(tokens)):
        for p in g.categories.get(category, ()):
            if tokens[i:i + len(p.tokens)] == p.tokens:
                return tokens[:i] + tokens[i + len(p.tokens):]
    return tokens
