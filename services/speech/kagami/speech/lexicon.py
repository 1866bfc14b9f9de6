"""What the recognizer can pronounce: the acoustic model's dictionary (CMUdict, shipped in the
PocketSphinx wheel) plus ``pronunciations.toml`` for the grammar's words it lacks ("cm", "estop",
"unpause" ...). Pure: reads two files, no recognizer."""

from __future__ import annotations

import functools
import re
import tomllib
from dataclasses import dataclass
from pathlib import Path

PRONUNCIATIONS = Path(__file__).with_name("pronunciations.toml")
_PHONES = re.compile(r"^[A-Z]{1,3}( [A-Z]{1,3})*$")


class LexiconError(ValueError):
    """A pronunciations file that cannot be used."""


@dataclass(frozen=True)
class Lexicon:
    """The dictionary's words and the extra pronunciations (word -> ARPABET phone strings)."""

    dictionary: frozenset[str]
    extra: dict[str, tuple[str, ...]]

    def speakable(self, word: str) -> bool:
        return word in self.dictionary or word in self.extra


def read_extra(path: Path = PRONUNCIATIONS) -> dict[str, tuple[str, ...]]:
    """``[words]`` of a pronunciations file: word -> its pronunciations (checked ARPABET strings)."""
    try:
        data = tomllib.loads(path.read_text(encoding="utf-8"))
    except (OSError, tomllib.TOMLDecodeError) as exc:
        raise LexiconError(f"cannot read pronunciations {path.name}: {exc}") from None
    out: dict[str, tuple[str, ...]] = {}
    for word, prons in data.get("words", {}).items():
        prons = [prons] if isinstance(prons, str) else prons
        if not prons or not all(isinstance(p, str) and _PHONES.match(p) for p in prons):
            raise LexiconError(f"{path.name}: {word!r} needs ARPABET phone strings like \"S IY EH M\"")
        out[word] = tuple(prons)
    return out


@functools.lru_cache(maxsize=4)
def dictionary_words(path: str) -> frozenset[str]:
    """The words of a CMUdict-format file (alternates ``word(2)`` folded into ``word``)."""
    with open(path, encoding="utf-8", errors="replace") as f:
        return frozenset(line.split(maxsplit=1)[0].split("(")[0] for line in f if line.strip())


def load_lexicon(dictionary: str, extra: Path = PRONUNCIATIONS) -> Lexicon:
    return Lexicon(dictionary_words(dictionary), read_extra(extra))
