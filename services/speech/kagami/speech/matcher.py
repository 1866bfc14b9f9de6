"""Matching token sequences against grammar patterns: every complete reading, as slot bindings.

A small backtracking matcher over the pattern elements of :mod:`kagami.speech.grammar`. It
returns *all* complete matches so the parser can refuse ambiguous utterances instead of guessing.
"""

from __future__ import annotations

from collections.abc import Iterator
from typing import Any

from .grammar import Element, Grammar, Pattern
from .numbers import parse_numbers

Slots = dict[str, Any]


def _bind(slots: Slots, slot: str, value: Any) -> Slots | None:
    if slot in slots and slots[slot] != value:
        return None
    return {**slots, slot: value}


def _element(e: Element, tokens: tuple[str, ...], i: int, slots: Slots, g: Grammar) -> Iterator[tuple[int, Slots]]:
    """Every way element ``e`` (ignoring its optional flag) matches at ``i``."""
    if e.kind == "word":
        if i < len(tokens) and tokens[i] == e.name:
            yield i + 1, slots
    elif e.kind == "cat":
        for p in g.categories[e.name]:
            n = len(p.tokens)
            if tokens[i:i + n] == p.tokens:
                bound = _bind(slots, e.slot, p.value)
                if bound is not None:
                    yield i + n, bound
    elif e.kind == "number":
        for value, j in parse_numbers(tokens, i, g.numbers):
            bound = _bind(slots, e.slot, value)
            if bound is not None:
                yield j, bound
    else:  # sub-pattern
        for alt in g.subpatterns[e.name]:
            yield from _sequence(alt.elements, 0, tokens, i, slots, g)


def _sequence(elements: tuple[Element, ...], k: int, tokens: tuple[str, ...], i: int, slots: Slots,
              g: Grammar) -> Iterator[tuple[int, Slots]]:
    """Every (end index, slots) where ``elements[k:]`` matches from token ``i``."""
    if k == len(elements):
        yield i, slots
        return
    e = elements[k]
    for j, s in _element(e, tokens, i, slots, g):
        yield from _sequence(elements, k + 1, tokens, j, s, g)
    if e.optional:
        yield from _sequence(elements, k + 1, tokens, i, slots, g)


def match(pattern: Pattern, tokens: tuple[str, ...], g: Grammar) -> list[Slots]:
    """Slot bindings of every reading in which ``pattern`` covers all of ``tokens``."""
    return [s for end, s in _sequence(pattern.elements, 0, tokens, 0, {}, g) if end == len(tokens)]
