"""Time-aligned words and phones, and their TextGrid files (praatio; tiers ``words``, ``phones``).

Silence is the phone ``SIL``; on reading, the MFA/Praat spellings ``""``, ``sil``, ``sp`` and
``spn`` all become ``SIL``, and gaps between phone intervals are filled with ``SIL``. On writing,
silent phone intervals are ``sil`` and words between words are empty, and boundaries that differ
only by float rounding (``3.4400000000000004`` and ``3.44``, as sums of durations give) are
written as one number, so praatio never sees an overlap.

The format is registered in crossmap's file registry: ``crossmap.load("a.TextGrid")`` and
``crossmap.save(alignment, "a.TextGrid")`` work once :mod:`dam` is imported.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np

from crossmap.describe import describe
from crossmap.io import register_format, save
from crossmap.io.atomic import scratch_file
from crossmap.validation import reading

from dam.errors import DamError, FormatError
from dam.phones.arpabet import SIL, normalize_phone

__all__ = ["Interval", "Alignment", "read_textgrid", "write_textgrid", "save_textgrid", "snap_boundaries",
           "fold_short_pauses", "without_short_pauses"]

#: Boundaries closer than this (seconds) are one boundary written twice with rounding error.
SNAP = 1e-6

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
    """Phones (and optionally words) on one time line; not changed once made (its tiers are tuples,
    its times kept as arrays).

    Parameters
    ----------
    phones : sequence of (start, end, label)
        Contiguous, increasing; labels are normalized to ARPAbet without stress, or ``SIL``.
    words : sequence of (start, end, word), optional
    """

    def __init__(self, phones, words=()):
        self.phones = tuple(Interval(float(s), float(e), normalize_phone(p)) for s, e, p in phones)
        self.words = tuple(Interval(float(s), float(e), str(w)) for s, e, w in words)
        if not self.phones:
            raise DamError("an alignment needs at least one phone")
        for tier, items in (("phones", self.phones), ("words", self.words)):
            for a, b in zip(items, items[1:]):
                if b.start < a.end - 1e-9:
                    raise DamError(f"{tier} overlap or go backwards at {b.start:.3f}s ({a.label} -> {b.label})")
            for it in items:
                if not it.end > it.start:
                    raise DamError(f"{tier}: interval {it.label!r} at {it.start:.3f}s has no duration")
        self._starts = np.array([p.start for p in self.phones])
        self._durations = np.array([p.end - p.start for p in self.phones])

    @property
    def labels(self) -> list[str]:
        return [p.label for p in self.phones]

    @property
    def starts(self) -> np.ndarray:
        """(n_phones,) s_j in seconds (a copy)."""
        return self._starts.copy()

    @property
    def durations(self) -> np.ndarray:
        """(n_phones,) d_j in seconds (a copy)."""
        return self._durations.copy()

    @property
    def end(self) -> float:
        return self.phones[-1].end

    def __len__(self) -> int:
        return len(self.phones)

    def __repr__(self) -> str:
        return f"Alignment({len(self.phones)} phones, {len(self.words)} words, {self.end:.2f}s)"


def fold_short_pauses(phones, shortest: float) -> list:
    """``phones`` (``(start, end, label)`` triples or :class:`Interval`) with every pause between
    two speech phones shorter than ``shortest`` seconds given to them, half each; ``(start, end,
    label)`` triples out. A pause at either end is kept: what comes beyond it is not known."""
    ph = [(p.start, p.end, p.label) if isinstance(p, Interval) else tuple(p) for p in phones]
    short = [0 < k < len(ph) - 1 and lab == SIL and e - s < shortest
             and ph[k - 1][2] != SIL and ph[k + 1][2] != SIL for k, (s, e, lab) in enumerate(ph)]
    if not any(short):
        return ph
    out, start = [], None
    for (s, e, lab), give in zip(ph, short):
        if give:
            start = 0.5 * (s + e)
            out[-1] = (out[-1][0], start, out[-1][2])
            continue
        out.append((s if start is None else start, e, lab))
        start = None
    return out


def without_short_pauses(alignment: Alignment, shortest: float) -> Alignment:
    """``alignment`` with every pause between two speech phones shorter than ``shortest`` seconds
    given to them, half each (:func:`fold_short_pauses`): a forced aligner splits such pauses out
    between words where the mouth does not rest (pocketsphinx's silence lasts 30 ms at least). The
    words are unchanged."""
    folded = fold_short_pauses(alignment.phones, shortest)
    if len(folded) == len(alignment.phones):
        return alignment
    return Alignment(folded, [(w.start, w.end, w.label) for w in alignment.words])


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
    with reading(path):
        path.open("rb").close()  # an unreadable file is an access error, not a format error
    if path.stat().st_size == 0:
        raise FormatError(path, "the file is empty (0 bytes); expected a TextGrid with a 'phones' tier")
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


def snap_boundaries(times: np.ndarray, tol: float = SNAP) -> np.ndarray:
    """``times`` with every run of values closer than ``tol`` to its neighbour replaced by the
    run's first value, so a boundary shared by two intervals (or two tiers) is one number."""
    times = np.asarray(times, dtype=np.float64)
    order = np.argsort(times, kind="stable")
    t = times[order]
    starts = np.concatenate([[True], np.diff(t) >= tol])
    first = t[starts][np.cumsum(starts) - 1]
    out = np.empty_like(times)
    out[order] = first
    return out


def save_textgrid(alignment: Alignment, stream) -> None:
    """Write tiers ``words`` and ``phones`` (long TextGrid format) to a text stream."""
    from praatio import textgrid

    edges = [(p.start, p.end) for p in alignment.phones] + [(w.start, w.end) for w in alignment.words]
    snapped = snap_boundaries(np.asarray(edges).reshape(-1)).reshape(-1, 2).tolist()
    n = len(alignment.phones)
    phones = [(s, e, "sil" if p.label == SIL else p.label) for (s, e), p in zip(snapped[:n], alignment.phones)]
    words = [(s, e, w.label) for (s, e), w in zip(snapped[n:], alignment.words)]
    t0, t1 = phones[0][0], phones[-1][1]
    tg = textgrid.Textgrid()
    tg.addTier(textgrid.IntervalTier("words", words, t0, t1))
    tg.addTier(textgrid.IntervalTier("phones", phones, t0, t1))
    with scratch_file(".TextGrid") as tmp:  # praatio writes only to a file name
        tg.save(tmp, format="long_textgrid", includeBlankSpaces=True)
        with open(tmp, encoding="utf-8", newline="") as f:
            stream.write(f.read())


def write_textgrid(alignment: Alignment, path: str | Path) -> None:
    """Write ``alignment`` as a TextGrid file, atomically (``crossmap.save`` does the same)."""
    save(alignment, path, format="textgrid")


@describe.register
def _(alignment: Alignment) -> dict:
    speech = [p for p in alignment.phones if p.label != SIL]
    return {"n_phones": len(alignment), "n_speech_phones": len(speech), "n_words": len(alignment.words),
            "duration_s": round(alignment.end - alignment.phones[0].start, 6),
            "speech_s": [round(speech[0].start, 6), round(speech[-1].end, 6)] if speech else [],
            "words": [w.label for w in alignment.words], "phones": alignment.labels}


register_format("textgrid", [".textgrid"], load=read_textgrid, save={Alignment: save_textgrid}, binary=False)
