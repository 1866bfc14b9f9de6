"""Numbers said in digits or words ("5", "2.5", "five", "twenty five", "two point five",
"one hundred", "half a", "two and a half"). The words come from the grammar file."""

from __future__ import annotations

import re
from collections.abc import Iterator
from dataclasses import dataclass

_DIGITS = re.compile(r"^\d+(?:\.\d+)?$")


@dataclass(frozen=True)
class NumberWords:
    """The number vocabulary of a grammar (section ``[numbers]``)."""

    units: dict[str, float]
    tens: dict[str, float]
    hundred: str
    point: str
    half: tuple[tuple[str, ...], ...]
    and_a_half: tuple[str, ...]

    def words(self) -> set[str]:
        """Every word that can be part of a number."""
        out = set(self.units) | set(self.tens) | {self.hundred, self.point} | set(self.and_a_half)
        for phrase in self.half:
            out |= set(phrase)
        return out


def _integer(tokens: tuple[str, ...], i: int, w: NumberWords) -> Iterator[tuple[float, int]]:
    """Every way an integer in words (0-999) or digits starts at ``i``: (value, next index)."""
    if i >= len(tokens):
        return
    t = tokens[i]
    if _DIGITS.match(t):
        yield float(t), i + 1
        return
    value: float | None = None
    j = i
    if t in w.units:
        value, j = w.units[t], i + 1
        if j < len(tokens) and tokens[j] == w.hundred:
            hundreds = value * 100
            yield hundreds, j + 1
            rest = list(_below_hundred(tokens, j + 1, w, allow_and=True))
            for v, k in rest:
                yield hundreds + v, k
            return
        yield value, j
        return
    for v, k in _below_hundred(tokens, i, w, allow_and=False):
        yield v, k


def _below_hundred(tokens: tuple[str, ...], i: int, w: NumberWords, *, allow_and: bool) -> Iterator[tuple[float, int]]:
    if allow_and and i < len(tokens) and tokens[i] == "and":
        i += 1
    if i >= len(tokens):
        return
    t = tokens[i]
    if t in w.tens:
        yield w.tens[t], i + 1
        if i + 1 < len(tokens) and tokens[i + 1] in w.units and 0 < w.units[tokens[i + 1]] < 10:
            yield w.tens[t] + w.units[tokens[i + 1]], i + 2
    elif t in w.units and allow_and:
        yield w.units[t], i + 1


def parse_numbers(tokens: tuple[str, ...], i: int, w: NumberWords) -> Iterator[tuple[float, int]]:
    """Every number that starts at token ``i``: (value, index after it). Several readings may exist
    ("twenty five" is 20 followed by "five", or 25); the grammar matcher tries each."""
    for phrase in w.half:
        if tokens[i:i + len(phrase)] == phrase:
            yield 0.5, i + len(phrase)
    for value, j in _integer(tokens, i, w):
        yield value, j
        if w.and_a_half and tokens[j:j + len(w.and_a_half)] == w.and_a_half:
            yield value + 0.5, j + len(w.and_a_half)
        if j < len(tokens) and tokens[j] == w.point and not _DIGITS.match(tokens[i]):
            digits = []
            k = j + 1
            while k < len(tokens) and tokens[k] in w.units and w.units[tokens[k]] < 10 and tokens[k] not in ("a", "an"):
                digits.append(int(w.units[tokens[k]]))
                k += 1
                yield value + float("0." + "".join(map(str, digits))), k
