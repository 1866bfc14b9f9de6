"""The speech grammar, loaded from its data file (paper Section V: "a context sensitive grammar
specified in advance"). This module only reads and checks the file; the phrases, categories,
patterns and rules all live in ``grammar.toml`` (or a file given with ``--grammar``).

Pattern syntax (one pattern = elements separated by spaces; a trailing ``?`` = optional):
``word`` a literal word; ``<cat>`` / ``<cat:slot>`` a phrase of a category bound to a slot;
``<number>`` a number in digits or words; ``<@name>`` one alternative of a sub-pattern.
"""

from __future__ import annotations

import functools
import tomllib
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Literal

from .numbers import NumberWords
from .tokens import tokenize

DEFAULT_GRAMMAR = Path(__file__).with_name("grammar.toml")
"""The grammar shipped with the service."""

COMMANDS = ("nudge", "hand", "stop", "resume", "estop", "reset", "repeat")
"""Command kinds a rule may produce (built by :mod:`kagami.speech.parser`)."""

ElementKind = Literal["word", "cat", "number", "sub"]


class GrammarError(ValueError):
    """A grammar file that cannot be used (says which file and what is wrong)."""


@dataclass(frozen=True)
class Element:
    """One element of a pattern."""

    kind: ElementKind
    name: str
    slot: str = ""
    optional: bool = False


@dataclass(frozen=True)
class Pattern:
    text: str
    elements: tuple[Element, ...]


@dataclass(frozen=True)
class Rule:
    command: str
    patterns: tuple[Pattern, ...]
    examples: tuple[str, ...]


@dataclass(frozen=True)
class Phrase:
    """One phrase of a category: its tokens, the entry it says and the entry's value."""

    tokens: tuple[str, ...]
    entry: str
    value: Any


@dataclass(frozen=True)
class Grammar:
    """A loaded, checked grammar."""

    source: str
    max_step_m: float
    default_step_m: float
    descriptors: dict[str, str]
    fillers: tuple[tuple[str, ...], ...]
    safety_estop: tuple[tuple[str, ...], ...]
    safety_stop: tuple[tuple[str, ...], ...]
    numbers: NumberWords
    categories: dict[str, tuple[Phrase, ...]]
    subpatterns: dict[str, tuple[Pattern, ...]]
    rules: tuple[Rule, ...]

    def entry_of(self, category: str, value: Any) -> str:
        """Entry name of ``value`` in ``category`` (e.g. the direction name of a vector)."""
        for phrase in self.categories.get(category, ()):
            if phrase.value == value:
                return phrase.entry
        return ""

    def words(self, category: str) -> set[str]:
        """Every word used by the phrases of ``category``."""
        return {t for p in self.categories.get(category, ()) for t in p.tokens}

    @functools.cached_property
    def vocabulary(self) -> frozenset[str]:
        """Every word the grammar knows (for the 'not in the grammar' rejection reason)."""
        out = set(self.numbers.words())
        for phrases in self.categories.values():
            for p in phrases:
                out |= set(p.tokens)
        for group in (self.fillers, self.safety_estop, self.safety_stop):
            for phrase in group:
                out |= set(phrase)
        patterns = [p for r in self.rules for p in r.patterns] + [p for ps in self.subpatterns.values() for p in ps]
        for pattern in patterns:
            out |= {e.name for e in pattern.elements if e.kind == "word"}
        return frozenset(out)

    def examples(self) -> tuple[str, ...]:
        return tuple(e for r in self.rules for e in r.examples)


def _phrases(values: Any, where: str) -> tuple[tuple[str, ...], ...]:
    if not isinstance(values, list) or not all(isinstance(v, str) for v in values):
        raise GrammarError(f"{where} must be a list of strings")
    out = tuple(tokenize(v) for v in values)
    if any(not p for p in out):
        raise GrammarError(f"{where} holds an empty phrase")
    return out


def parse_pattern(text: str, categories: dict[str, Any], subpatterns: set[str], where: str) -> Pattern:
    """Parse one pattern string; unknown categories or sub-patterns are errors."""
    elements = []
    for raw in text.split():
        optional = raw.endswith("?")
        body = raw[:-1] if optional else raw
        if body.startswith("<") and body.endswith(">"):
            inner = body[1:-1]
            if inner.startswith("@"):
                name = inner[1:]
                if name not in subpatterns:
                    raise GrammarError(f"{where}: pattern {text!r} uses unknown sub-pattern {name!r}")
                elements.append(Element("sub", name, optional=optional))
                continue
            name, _, slot = inner.partition(":")
            if name == "number":
                elements.append(Element("number", "number", slot or "number", optional))
            elif name in categories:
                elements.append(Element("cat", name, slot or name, optional))
            else:
                raise GrammarError(f"{where}: pattern {text!r} uses unknown category {name!r}")
        else:
            words = tokenize(body)
            if len(words) != 1 or words[0] != body:
                raise GrammarError(f"{where}: pattern {text!r}: literal {body!r} must be one lower-case word")
            elements.append(Element("word", body, optional=optional))
    if not elements or all(e.optional for e in elements):
        raise GrammarError(f"{where}: pattern {text!r} must have a required element")
    return Pattern(text, tuple(elements))


def _section(data: dict, name: str, source: str) -> Any:
    if name not in data:
        raise GrammarError(f"{source}: missing section [{name}]")
    return data[name]


def _numbers(raw: dict, source: str) -> NumberWords:
    try:
        return NumberWords(units={k: float(v) for k, v in raw["units"].items()},
                           tens={k: float(v) for k, v in raw["tens"].items()},
                           hundred=str(raw["hundred"]), point=str(raw["point"]),
                           half=_phrases(raw["half"], f"{source}: numbers.half"),
                           and_a_half=tokenize(str(raw.get("and_a_half", ""))))
    except (KeyError, TypeError, ValueError, AttributeError) as exc:
        raise GrammarError(f"{source}: bad [numbers] section: {exc}") from None


def _categories(raw: dict, source: str) -> dict[str, tuple[Phrase, ...]]:
    out: dict[str, tuple[Phrase, ...]] = {}
    for cat, entries in raw.items():
        if not isinstance(entries, dict) or not entries:
            raise GrammarError(f"{source}: category {cat!r} must hold entries")
        phrases: list[Phrase] = []
        for entry, body in entries.items():
            where = f"{source}: categories.{cat}.{entry}"
            if not isinstance(body, dict) or "value" not in body or "phrases" not in body:
                raise GrammarError(f"{where} needs 'value' and 'phrases'")
            value = body["value"]
            if isinstance(value, list):
                value = tuple(float(v) for v in value)
            phrases += [Phrase(p, entry, value) for p in _phrases(body["phrases"], f"{where}.phrases")]
        out[cat] = tuple(phrases)
    return out


def _check_values(g: Grammar) -> None:
    for cat in ("direction", "dirverb"):
        for p in g.categories.get(cat, ()):
            if not (isinstance(p.value, tuple) and len(p.value) == 3 and abs(sum(v * v for v in p.value) - 1.0) < 1e-9):
                raise GrammarError(f"{g.source}: {cat}.{p.entry} must be a unit 3-vector, got {p.value!r}")
    for cat in ("unit", "magnitude"):
        for p in g.categories.get(cat, ()):
            if not (isinstance(p.value, (int, float)) and p.value > 0):
                raise GrammarError(f"{g.source}: {cat}.{p.entry} must be a positive length in metres")
    for p in g.categories.get("side", ()):
        if p.value not in ("left", "right", "both"):
            raise GrammarError(f"{g.source}: side.{p.entry} must be left, right or both")
    for p in g.categories.get("hand_action", ()):
        if p.value not in ("open", "close"):
            raise GrammarError(f"{g.source}: hand_action.{p.entry} must be open or close")
    if not 0 < g.default_step_m <= g.max_step_m:
        raise GrammarError(f"{g.source}: need 0 < default_step_m <= max_step_m")
    missing = {"left", "right"} - set(g.descriptors)
    if missing:
        raise GrammarError(f"{g.source}: [descriptors] lacks {', '.join(sorted(missing))}")


def load_grammar(path: Path | str = DEFAULT_GRAMMAR) -> Grammar:
    """Read and check a grammar file. Raises GrammarError (a ValueError) saying what is wrong."""
    path = Path(path)
    source = path.name
    try:
        data = tomllib.loads(path.read_text(encoding="utf-8"))
    except OSError as exc:
        raise GrammarError(f"cannot read grammar {path}: {exc.strerror}") from None
    except tomllib.TOMLDecodeError as exc:
        raise GrammarError(f"{source}: not valid TOML: {exc}") from None
    return grammar_from_dict(data, source)


def grammar_from_dict(data: dict, source: str = "<grammar>") -> Grammar:
    """Build a grammar from the parsed TOML document."""
    limits = _section(data, "limits", source)
    categories = _categories(_section(data, "categories", source), source)
    sub_raw = data.get("subpatterns", {})
    sub_names = set(sub_raw)
    subpatterns: dict[str, tuple[Pattern, ...]] = {}
    for name, alts in sub_raw.items():
        pats = tuple(parse_pattern(a, categories, set(), f"{source}: subpatterns.{name}") for a in alts)
        subpatterns[name] = pats
    rules = []
    for i, r in enumerate(_section(data, "rules", source)):
        where = f"{source}: rules[{i}]"
        if r.get("command") not in COMMANDS:
            raise GrammarError(f"{where}: command must be one of {', '.join(COMMANDS)}, got {r.get('command')!r}")
        pats = tuple(parse_pattern(p, categories, sub_names, where) for p in r.get("patterns", []))
        if not pats:
            raise GrammarError(f"{where}: no patterns")
        rules.append(Rule(r["command"], pats, tuple(r.get("examples", []))))
    fillers = data.get("fillers", {}).get("phrases", [])
    safety = data.get("safety", {})
    try:
        g = Grammar(source=source, max_step_m=float(limits["max_step_m"]),
                    default_step_m=float(limits["default_step_m"]),
                    descriptors=dict(_section(data, "descriptors", source)),
                    fillers=_phrases(fillers, f"{source}: fillers.phrases"),
                    safety_estop=_phrases(safety.get("estop", []), f"{source}: safety.estop"),
                    safety_stop=_phrases(safety.get("stop", []), f"{source}: safety.stop"),
                    numbers=_numbers(_section(data, "numbers", source), source),
                    categories=categories, subpatterns=subpatterns, rules=tuple(rules))
    except (KeyError, TypeError) as exc:
        raise GrammarError(f"{source}: bad [limits]: {exc}") from None
    _check_values(g)
    return g
