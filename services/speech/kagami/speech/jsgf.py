"""The recognizer's JSGF grammar, generated from the typed grammar (``grammar.toml``), so that every
typed phrasing is speakable and nothing else is (paper Section V: "a context sensitive grammar
specified in advance"; the recognizer and the parser share one grammar file).

Translation, element by element (``kagami.speech.grammar`` pattern syntax):

- a rule's patterns become one JSGF rule ``<rule_<i>_<command>>`` (alternatives), all of them
  alternatives of the public rule ``<command>``;
- ``<cat>`` / ``<cat:slot>`` -> ``<cat_<cat>>``, the alternatives of every phrase of the category;
- ``<@name>`` -> ``<sub_<name>>``; ``<number>`` -> ``<number>``, built from the ``[numbers]`` words
  exactly as :mod:`kagami.speech.numbers` reads them (digits are written, never spoken: "5 cm" is
  said "five centimetres", which the parser reads as the same number);
- an optional element ``x?`` -> ``[x]``; up to two filler phrases may precede the command and one
  follow it (``[<filler>] [<filler>] <command> [<filler>]``: "robot, could you ... please"; typed
  text may hold any number anywhere);
- the safety keywords need no rule of their own: every one of them is a phrase of the stop /
  emergency stop rules.

A phrase holding a word the recognizer cannot pronounce (in neither the acoustic model's
dictionary nor ``pronunciations.toml``) is left out and reported (``Jsgf.unspeakable``); a pattern
element left with no speakable phrase drops its pattern. The shipped grammar has none (a test).
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

from .grammar import Element, Grammar, Pattern
from .tokens import drop_phrases, tokenize

Speakable = Callable[[str], bool]
"""Whether the recognizer can pronounce a word."""

TOP_RULE = "utterance"
MAX_FILLERS_BEFORE = 2
MAX_FILLERS_AFTER = 1


@dataclass(frozen=True)
class Jsgf:
    """A generated grammar: its JSGF text, the words it uses and what had to be left out."""

    text: str
    words: frozenset[str]
    unspeakable: tuple[str, ...]
    """Phrases or patterns left out because a word cannot be pronounced (``"cat side: 'xyz'"``)."""


def _alternatives(items: list[str]) -> str:
    unique = list(dict.fromkeys(items))
    return " | ".join(f"({i})" if " " in i else i for i in unique)


def _phrase(tokens: tuple[str, ...], speakable: Speakable) -> str | None:
    return " ".join(tokens) if tokens and all(speakable(t) for t in tokens) else None


class _Builder:
    def __init__(self, g: Grammar, speakable: Speakable) -> None:
        self.g = g
        self.speakable = speakable
        self.rules: dict[str, str] = {}
        self.left_out: list[str] = []
        self.words: set[str] = set()

    def phrases(self, name: str, phrases: list[tuple[str, ...]], where: str) -> str | None:
        """Rule ``<name>`` with the speakable phrases as alternatives (None when none is)."""
        spoken = []
        for p in phrases:
            text = _phrase(p, self.speakable)
            if text is None:
                self.left_out.append(f"{where}: {' '.join(p)!r}")
            else:
                spoken.append(text)
                self.words.update(p)
        if not spoken:
            return None
        self.rules[name] = _alternatives(spoken)
        return f"<{name}>"

    def number(self) -> str | None:
        """``<number>``: the number words of :func:`kagami.speech.numbers.parse_numbers`."""
        w = self.g.numbers
        if "number" in self.rules:
            return "<number>"
        units = [(k,) for k in w.units]
        small = [(k,) for k, v in w.units.items() if 0 < v < 10]
        decimal = [(k,) for k, v in w.units.items() if v < 10 and k not in ("a", "an")]
        unit = self.phrases("n_unit", units, "numbers.units")
        tens = self.phrases("n_tens", [(k,) for k in w.tens], "numbers.tens")
        digit = self.phrases("n_digit", small, "numbers.units")
        dec = self.phrases("n_decimal", decimal, "numbers.units")
        half = self.phrases("n_half", list(w.half), "numbers.half")
        if unit is None:
            return None
        below = f"{tens} [{digit}]" if tens and digit else tens
        if below:
            self.rules["n_below100"] = below
        hundred = self._word(w.hundred)
        rest = [r for r in ("<n_below100>" if below else None, unit) if r]
        tail = f" [{hundred} [[{self._word('and') or 'and'}] ({' | '.join(rest)})]]" if hundred else ""
        ints = [f"{unit}{tail}"] + (["<n_below100>"] if below else [])
        self.rules["n_integer"] = " | ".join(f"({i})" for i in ints)
        after = []
        if w.and_a_half and all(self.speakable(t) for t in w.and_a_half):
            after.append(" ".join(w.and_a_half))
            self.words.update(w.and_a_half)
        point = self._word(w.point)
        if point and dec:
            after.append(f"{point} {dec}+")
        body = "<n_integer>" + (f" [{_alternatives(after)}]" if after else "")
        self.rules["number"] = _alternatives(([half] if half else []) + [body])
        return "<number>"

    def _word(self, word: str) -> str | None:
        if word and self.speakable(word):
            self.words.add(word)
            return word
        return None

    def element(self, e: Element, where: str) -> str | None:
        if e.kind == "word":
            out = self._word(e.name)
            if out is None:
                self.left_out.append(f"{where}: word {e.name!r}")
        elif e.kind == "number":
            out = self.number()
        elif e.kind == "cat":
            name = f"cat_{e.name}"
            out = f"<{name}>" if name in self.rules else self.phrases(
                name, [p.tokens for p in self.g.categories[e.name]], f"category {e.name}")
        else:
            name = f"sub_{e.name}"
            if name not in self.rules:
                alts = [p for p in (self.pattern(a, f"sub-pattern {e.name}") for a in self.g.subpatterns[e.name]) if p]
                if alts:
                    self.rules[name] = _alternatives(alts)
            out = f"<{name}>" if name in self.rules else None
        if out is None:
            return None
        return f"[{out}]" if e.optional else out

    def pattern(self, p: Pattern, where: str) -> str | None:
        parts = [self.element(e, f"{where} {p.text!r}") for e in p.elements]
        if any(x is None for x in parts):
            self.left_out.append(f"{where}: pattern {p.text!r}")
            return None
        return " ".join(parts)  # type: ignore[arg-type]


def generate(g: Grammar, speakable: Speakable) -> Jsgf:
    """The JSGF grammar of ``g`` (top rule ``<utterance>``), for a recognizer that can say the
    words for which ``speakable`` is true."""
    b = _Builder(g, speakable)
    commands = []
    for i, rule in enumerate(g.rules):
        alts = [p for p in (b.pattern(pat, f"rule {rule.command}") for pat in rule.patterns) if p]
        if alts:
            name = f"rule_{i}_{rule.command}"
            b.rules[name] = _alternatives(alts)
            commands.append(f"<{name}>")
    if not commands:
        raise ValueError(f"{g.source}: no rule of the grammar can be spoken")
    b.rules["command"] = " | ".join(commands)
    filler = b.phrases("filler", list(g.fillers), "fillers") if g.fillers else None
    # at most MAX_FILLERS_BEFORE filler phrases before the command and MAX_FILLERS_AFTER after it
    # ("robot, could you ... please"): an unbounded filler loop lets the search explain any speech
    # as fillers around a short command (a false accept) and pads real commands with fillers
    top = (" ".join([f"[{filler}]"] * MAX_FILLERS_BEFORE + ["<command>"] + [f"[{filler}]"] * MAX_FILLERS_AFTER)
           if filler else "<command>")
    lines = ["#JSGF V1.0;", "", "grammar kagami;", "", f"public <{TOP_RULE}> = {top};", ""]
    lines += [f"<{name}> = {body};" for name, body in b.rules.items()]
    return Jsgf("\n".join(lines) + "\n", frozenset(b.words), tuple(dict.fromkeys(b.left_out)))


def _number_words(token: str, g: Grammar) -> list[str]:
    """Digits as the grammar's number words ("25" -> twenty five, "2.5" -> two point five)."""
    w = g.numbers
    word_of = {int(v): k for k, v in reversed(list(w.units.items())) if k not in ("a", "an", "oh")}
    tens_of = {int(v): k for k, v in w.tens.items()}
    whole, _, frac = token.partition(".")
    n = int(whole)

    def below_hundred(x: int) -> list[str]:
        if x in word_of:
            return [word_of[x]]
        return [tens_of[x - x % 10]] + ([word_of[x % 10]] if x % 10 else [])

    if n >= 1000:
        raise ValueError(f"{token}: numbers of the grammar go up to 999")
    out = below_hundred(n) if n < 100 else [word_of[n // 100], w.hundred] + (below_hundred(n % 100) if n % 100 else [])
    if frac:
        out += [w.point] + [word_of[int(d)] for d in frac]
    return out


def spoken_form(text: str, g: Grammar) -> str:
    """How a typed phrasing is said: digits as number words, filler words dropped ("move the left
    hand up 5 cm, please" -> "move the left hand up five cm")."""
    out: list[str] = []
    for t in drop_phrases(tokenize(text), g.fillers):
        out += _number_words(t, g) if t[0].isdigit() else [t]
    return " ".join(out)
