"""Transcripts as people and corpora write them, turned into the words a forced aligner can say.

Case, punctuation and accents are dropped; numbers are spelled out (``10`` -> ``ten``, ``1999`` ->
``nineteen ninety nine``, ``3.5`` -> ``three point five``, ``21st`` -> ``twenty first``, ``$5``,
``50%``); hyphenated words are split unless the lexicon knows them whole; a few abbreviations
(``Mr.``, ``Dr.``, ``&``) are expanded. Bracketed tokens as corpora write them (``[laughter]``,
``<VOCNOISE>``, ``{NOISE}``, ``[adif]``, ``<sil>``, ``((...))``) are noise: they are dropped, and
the aligner's optional silence and noise between words absorbs them. A bracketed hesitation
(``(um)``, ``[uh]``, ``{hmm}``) is an optional word: aligned where it is heard, silence where not.
"""

from __future__ import annotations

import re
import unicodedata
from collections.abc import Callable
from dataclasses import dataclass

__all__ = ["Token", "Transcript", "normalize_transcript", "number_words", "HESITATIONS"]

#: Hesitations that a bracket turns into optional words rather than noise.
HESITATIONS = frozenset({"um", "uh", "er", "erm", "ah", "eh", "hm", "hmm", "mm", "mhm", "uhm", "uh-huh", "oh"})

_ABBREVIATIONS = {"mr": "mister", "mrs": "missus", "ms": "miz", "dr": "doctor", "prof": "professor",
                  "vs": "versus", "etc": "et cetera", "st": "saint", "jr": "junior", "sr": "senior"}
_SYMBOLS = {"&": " and ", "+": " plus ", "=": " equals ", "@": " at "}

_ONES = ("zero one two three four five six seven eight nine ten eleven twelve thirteen fourteen fifteen "
         "sixteen seventeen eighteen nineteen").split()
_TENS = "_ _ twenty thirty forty fifty sixty seventy eighty ninety".split()
_SCALES = ((10**12, "trillion"), (10**9, "billion"), (10**6, "million"), (1000, "thousand"))
_ORDINAL_WORDS = {"one": "first", "two": "second", "three": "third", "five": "fifth", "eight": "eighth",
                  "nine": "ninth", "twelve": "twelfth"}

# A bracket group standing alone; mid-word groups like "(be)cause" are the unspoken part of a word.
_GROUP = re.compile(r"\(\([^)]*\)\)|\[[^\]]*\]|<[^>]*>|\{[^}]*\}|\([^)]*\)")
_NUMBER = re.compile(r"""(?P<cur>[$£€])?(?P<sign>[-−])?
    (?P<num>\d{1,3}(?:,\d{3})+|\d+)(?:\.(?P<frac>\d+))?
    (?P<suffix>st|nd|rd|th|s|%)?$""", re.X)


@dataclass(frozen=True)
class Token:
    """A word to align: ``text`` as the lexicon spells it, ``original`` as the transcript did."""

    text: str
    original: str
    optional: bool = False


@dataclass(frozen=True)
class Transcript:
    """Normalized words, plus the noise tokens that were dropped."""

    tokens: tuple[Token, ...]
    noise: tuple[str, ...] = ()

    @property
    def words(self) -> list[str]:
        return [t.text for t in self.tokens]


def _under_1000(n: int) -> list[str]:
    out = []
    if n >= 100:
        out += [_ONES[n // 100], "hundred"]
        n %= 100
    if n >= 20:
        out.append(_TENS[n // 10])
        n %= 10
        if n:
            out.append(_ONES[n])
    elif n or not out:
        out.append(_ONES[n])
    return out


def number_words(n: int, *, year: bool = False, ordinal: bool = False) -> list[str]:
    """English words for a non-negative integer.

    ``year=True`` reads 1100-1999 and 2010-2099 in pairs (``1999`` -> nineteen ninety nine,
    ``1900`` -> nineteen hundred, ``1905`` -> nineteen oh five); ``ordinal=True`` makes the last
    word an ordinal (``21`` -> twenty first).
    """
    if n < 0:
        raise ValueError(f"number_words: n must be non-negative, got {n}")
    if year and (1100 <= n <= 1999 or 2010 <= n <= 2099) and not ordinal:
        hi, lo = divmod(n, 100)
        tail = ["hundred"] if lo == 0 else (["oh", _ONES[lo]] if lo < 10 else _under_1000(lo))
        return _under_1000(hi) + tail
    out, rest = [], n
    for value, name in _SCALES:
        if rest >= value:
            out += number_words(rest // value) + [name]
            rest %= value
    if rest or not out:
        out += _under_1000(rest)
    if ordinal:
        last = out[-1]
        out[-1] = _ORDINAL_WORDS.get(last) or (last[:-1] + "ieth" if last.endswith("y") else last + "th")
    return out


def _number(token: str) -> list[str] | None:
    """Words for a numeric token (``10``, ``1,000``, ``3.5``, ``21st``, ``1990s``, ``$5``, ``50%``)."""
    m = _NUMBER.match(token)
    if not m:
        return None
    digits = m["num"].replace(",", "")
    n, suffix = int(digits), m["suffix"]
    plain = "," not in m["num"] and m["frac"] is None and not m["cur"] and not m["sign"]
    if suffix in ("st", "nd", "rd", "th") and m["frac"] is None:
        words = number_words(n, ordinal=True)
    else:
        words = number_words(n, year=plain and len(digits) == 4)
        if suffix == "s":  # "1990s": the plural of the last word
            last = words[-1]
            words[-1] = last[:-1] + "ies" if last.endswith("y") else last + "s"
    if m["frac"] is not None:
        words += ["point"] + [_ONES[int(d)] for d in m["frac"]]
    if m["sign"]:
        words = ["minus"] + words
    if suffix == "%":
        words.append("percent")
    if m["cur"]:
        words.append({"$": "dollars", "£": "pounds", "€": "euros"}[m["cur"]] if n != 1 or m["frac"] else
                     {"$": "dollar", "£": "pound", "€": "euro"}[m["cur"]])
    return words


def _ascii(text: str) -> str:
    text = unicodedata.normalize("NFKD", text)
    text = text.translate({0x2018: "'", 0x2019: "'", 0x02BC: "'", 0x2013: " ", 0x2014: " ", 0x2212: "-"})
    return "".join(c for c in text if not unicodedata.combining(c))


def _words(chunk: str, known: Callable[[str], bool]) -> list[str]:
    """Spoken words of one whitespace-free chunk of ordinary (non-bracketed) text."""
    chunk = chunk.strip(".,;:!?\"'()[]{}<>*_~`|/\\")
    if not chunk:
        return []
    low = chunk.lower()
    if low in _ABBREVIATIONS:
        return _ABBREVIATIONS[low].split()
    numeric = _number(low)
    if numeric is not None:
        return numeric
    if known(low):
        return [low]
    if "-" in low:
        return [w for part in low.split("-") for w in _words(part, known)]
    # Letters next to digits ("mp3", "3d") are read apart; other punctuation separates words.
    parts = re.findall(r"[a-z']+|\d+(?:[.,]\d+)*(?:st|nd|rd|th)?", low)
    if len(parts) == 1 and parts[0] == low:
        return [low.strip("'")] if low.strip("'") else []
    return [w for part in parts for w in _words(part, known)]


def normalize_transcript(text: str, known: Callable[[str], bool] | None = None) -> Transcript:
    """Normalize a transcript into aligner words.

    Parameters
    ----------
    text : str
        The transcript as written (any case, punctuation, numbers, noise tokens).
    known : callable, optional
        ``known(word) -> bool``: whether the lexicon has ``word``; hyphenated words it knows
        (``uh-huh``, ``x-ray``) stay whole. By default every hyphenated word is split.

    Returns
    -------
    Transcript
        ``tokens`` in spoken order and the dropped ``noise`` tokens.
    """
    if not isinstance(text, str):
        raise TypeError(f"text must be a str, got {type(text).__name__}")
    known = known or (lambda word: False)
    text = _ascii(text)
    for symbol, spoken in _SYMBOLS.items():
        text = text.replace(symbol, spoken)
    tokens, noise = [], []
    pos = 0
    for m in _GROUP.finditer(text):
        before, after = text[m.start() - 1:m.start()], text[m.end():m.end() + 1]
        standalone = not (before.isalnum() or after.isalnum())
        for chunk in text[pos:m.start()].split():
            tokens += [Token(w, chunk) for w in _words(chunk, known)]
        pos = m.end()
        if not standalone:
            continue  # "(be)cause": the bracketed letters were not spoken
        inner = m.group().strip("()[]{}<> ").lower()
        if inner in HESITATIONS:
            tokens.append(Token(inner, m.group(), optional=True))
        else:
            noise.append(m.group())
    for chunk in text[pos:].split():
        tokens += [Token(w, chunk) for w in _words(chunk, known)]
    return Transcript(tuple(tokens), tuple(noise))
