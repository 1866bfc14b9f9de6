"""Utterance normalization: the token sequence the grammar is matched against (paper Section V).

Case and punctuation never matter: text is lower-cased, apostrophes are dropped ("that's" ->
"thats"), hyphens and every other non-alphanumeric character separate words, and a number glued
to a unit is split ("5cm" -> "5 cm"). Decimal points between digits are kept ("2.5").
"""

from __future__ import annotations

import re

_TOKEN = re.compile(r"\d+(?:[.,]\d+)?|[a-z]+")


def tokenize(text: str) -> tuple[str, ...]:
    """Lower-case word and number tokens of ``text`` (decimal commas become points)."""
    lowered = text.lower().replace("'", "").replace("\u2019", "")
    return tuple(t.replace(",", ".") for t in _TOKEN.findall(lowered))


def drop_phrases(tokens: tuple[str, ...], phrases: tuple[tuple[str, ...], ...]) -> tuple[str, ...]:
    """``tokens`` without any occurrence of the given phrases (longest phrase first at each position)."""
    ordered = sorted(phrases, key=len, reverse=True)
    out: list[str] = []
    i = 0
    while i < len(tokens):
        for phrase in ordered:
            if phrase and tokens[i:i + len(phrase)] == phrase:
                i += len(phrase)
                break
        else:
            out.append(tokens[i])
            i += 1
    return tuple(out)


def contains_phrase(tokens: tuple[str, ...], phrase: tuple[str, ...]) -> bool:
    """True when ``phrase`` occurs as a contiguous run of ``tokens``."""
    n = len(phrase)
    return n > 0 and any(tokens[i:i + n] == phrase for i in range(len(tokens) - n + 1))
