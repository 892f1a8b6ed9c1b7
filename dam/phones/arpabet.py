"""Phone set (ARPAbet 39 + SIL), phone classes and viseme classes.

Stress digits are split off the vowels (:func:`split_stress`: the virtual actor's duration model
uses them, the phone labels do not); every spelling of silence becomes ``SIL``.
"""

from __future__ import annotations

import functools
import re

from dam.errors import DamError

__all__ = ["ARPABET", "SIL", "BILABIALS", "PHONES", "VOWELS", "PHONE_CLASS", "VISEME_CLASS", "normalize_phone",
           "split_stress"]

SIL = "SIL"
VOWELS = ("AA", "AE", "AH", "AO", "AW", "AY", "EH", "ER", "EY", "IH", "IY", "OW", "OY", "UH", "UW")
CONSONANTS = ("B", "CH", "D", "DH", "F", "G", "HH", "JH", "K", "L", "M", "N", "NG", "P", "R", "S",
              "SH", "T", "TH", "V", "W", "Y", "Z", "ZH")
ARPABET = tuple(sorted(VOWELS + CONSONANTS))
BILABIALS = ("B", "M", "P")  # the phones whose lips must close
PHONES = ARPABET + (SIL,)

#: Manner classes, used by the duration model.
PHONE_CLASS = {
    **{p: "vowel" for p in ("AA", "AE", "AH", "AO", "EH", "ER", "IH", "IY", "UH", "UW")},
    **{p: "diphthong" for p in ("AW", "AY", "EY", "OW", "OY")},
    **{p: "stop" for p in ("B", "D", "G", "K", "P", "T")},
    **{p: "affricate" for p in ("CH", "JH")},
    **{p: "fricative" for p in ("DH", "F", "HH", "S", "SH", "TH", "V", "Z", "ZH")},
    **{p: "nasal" for p in ("M", "N", "NG")},
    **{p: "approximant" for p in ("L", "R", "W", "Y")},
    SIL: "silence",
}

#: Visual classes of phones (what the lips do), the context classes of the mode search.
VISEME_CLASS = {
    **{p: "bilabial" for p in BILABIALS},
    **{p: "labiodental" for p in ("F", "V")},
    **{p: "dental" for p in ("DH", "TH")},
    **{p: "alveolar" for p in ("D", "L", "N", "S", "T", "Z")},
    **{p: "postalveolar" for p in ("CH", "JH", "SH", "ZH", "R")},
    **{p: "velar" for p in ("G", "K", "NG", "HH")},
    **{p: "rounded" for p in ("AO", "OW", "OY", "UH", "UW", "W", "ER")},
    **{p: "spread" for p in ("EH", "EY", "IH", "IY", "Y", "AE")},
    **{p: "open" for p in ("AA", "AH", "AW", "AY")},
    SIL: "silence",
}

_SILENCES = {"", "sil", "sp", "spn", "sil0", "<sil>", "silence", "pau"}


@functools.lru_cache(maxsize=4096)
def normalize_phone(label: str) -> str:
    """ARPAbet label without stress digit, upper case; silence spellings become ``SIL``.

    Memoized: an alignment of 10,000 phones holds a few dozen labels, and synthesis makes
    alignments again (short pauses folded)."""
    lab = label.strip()
    if lab.lower() in _SILENCES:
        return SIL
    lab = re.sub(r"[012]$", "", lab.upper())
    if lab not in PHONES:
        raise DamError(f"unknown phone label {label!r}; expected ARPAbet (e.g. AA, B, CH) or silence")
    return lab


def split_stress(phone: str) -> tuple[str, int | None]:
    """``"EH1"`` -> ``("EH", 1)``; consonants have stress None."""
    m = re.fullmatch(r"([A-Z]+)([012])?", phone.upper())
    if not m:
        raise DamError(f"bad phone {phone!r}")
    return m.group(1), (int(m.group(2)) if m.group(2) else None)
