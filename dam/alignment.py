"""Time-aligned words and phones, and their TextGrid files (praatio; tiers ``words``, ``phones``).

Silence is the phone ``SIL``; on reading, the MFA/Praat spellings ``""``, ``sil``, ``sp`` and
``spn`` all become ``SIL``, and gaps between phone intervals are filled with ``SIL``. On writing,
silent phone intervals are ``sil`` and words between words are empty.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np

from crossmap.io.atomic import atomic_path

from .errors import DamError, FormatError
from .phones import SIL, normalize_phone

__all__ = ["Interval", "Alignment", "read_textgrid", "write_textgrid"]

_SILENT_WORDS = {"", "sil", "sp", "spn", "<sil>"}


@dataclass(frozen=True)
class Interval:
    start: float
    end: float
    label: str

    @property
    def duration(self) -> float:
        return self.end - self.start


class Alignment:
    """Phones (and optionally words) on one time line.

    Parameters
    ----------
    phones : sequence of (start, end, label)
        Contiguous, increasing; labels are normalized to ARPAbet without stress, or ``SIL``.
    words : sequence of (start, end, word), optional
    """

    def __init__(self, phones, words=()):
        self.phones = [Interval(float(s), float(e), normalize_phone(p)) for s, e, p in phones]
        self.words = [Interval(float(s), float(e), str(w)) for s, e, w in words]
        if not self.phones:
            raise DamError("an alignment needs at least one phone")
        for tier, items in (("phones", self.phones), ("words", self.words)):
            for a, b in zip(items, items[1:]):
                if b.start < a.end - 1e-9:
                    raise DamError(f"{tier} overlap or go backwards at {b.start:.3f}s ({a.label} -> {b.label})")
            for it in items:
                if not it.end > it.start:
                    raise DamError(f"{tier}: interval {it.label!r} at {it.start:.3f}s has no duration")

    @property
    def labels(self) -> list[str]:
        return [p.label for p in self.phones]

    @property
    def starts(self) -> np.ndarray:
        """(n_phones,) s_j in seconds."""
        return np.array([p.start for p in self.phones])

    @property
    def durations(self) -> np.ndarray:
        """(n_phones,) d_j in seconds."""
        return np.array([p.duration for p in self.phones])

    @property
    def end(self) -> float:
        return self.phones[-1].end

    def __len__(self) -> int:
        return len(self.phones)

    def __repr__(self) -> str:
        return f"Alignment({len(self.phones)} phones, {len(self.words)} words, {self.end:.2f}s)"


def _fill_silence(intervals, t0: float, t1: float):
    """Contiguous phones from t0 to t1: gaps become SIL, adjacent SILs merge."""
    out, t = [], t0
    for s, e, lab in intervals:
        if s > t + 1e-9:
            out.append((t, s, SIL))
        out.append((s, e, lab))
        t = e
    if t1 > t + 1e-9:
        out.append((t, t1, SIL))
    merged = []
    for s, e, lab in out:
        if merged and lab == SIL and merged[-1][2] == SIL:
            merged[-1] = (merged[-1][0], e, SIL)
        else:
            merged.append((s, e, lab))
    return merged


def read_textgrid(path: str | Path) -> Alignment:
    """Read the ``phones`` (and ``words``, if present) tier of a TextGrid."""
    from praatio import textgrid

    path = Path(path)
    if not path.is_file():
        raise FormatError(path, "file not found")
    try:
        tg = textgrid.openTextgrid(str(path), includeEmptyIntervals=True)
    except Exception as e:  # praatio raises assorted errors on malformed files
        raise FormatError(path, f"not a readable TextGrid ({type(e).__name__}: {e})") from None
    names = {n.lower(): n for n in tg.tierNames}
    if "phones" not in names:
        raise FormatError(path, f"no 'phones' tier (tiers: {', '.join(tg.tierNames) or 'none'})")
    try:
        raw = [(e.start, e.end, normalize_phone(e.label)) for e in tg.getTier(names["phones"]).entries]
        phones = _fill_silence(raw, tg.minTimestamp, tg.maxTimestamp)
        words = []
        if "words" in names:
            words = [(e.start, e.end, e.label.strip()) for e in tg.getTier(names["words"]).entries
                     if e.label.strip().lower() not in _SILENT_WORDS]
        return Alignment(phones, words)
    except DamError as e:
        raise FormatError(path, str(e)) from None


def write_textgrid(alignment: Alignment, path: str | Path) -> None:
    """Write tiers ``words`` and ``phones`` (long TextGrid format), atomically."""
    from praatio import textgrid

    t0, t1 = alignment.phones[0].start, alignment.end
    tg = textgrid.Textgrid()
    words = [(w.start, w.end, w.label) for w in alignment.words]
    phones = [(p.start, p.end, "sil" if p.label == SIL else p.label) for p in alignment.phones]
    tg.addTier(textgrid.IntervalTier("words", words, t0, t1))
    tg.addTier(textgrid.IntervalTier("phones", phones, t0, t1))
    with atomic_path(path) as tmp:
        tg.save(tmp, format="long_textgrid", includeBlankSpaces=True)
