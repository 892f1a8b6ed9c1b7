"""Aligning a folder of recordings as a batch (``dam align-batch``): the items and the task
:func:`crossmap.batch.run_batch` runs per item."""

from __future__ import annotations

import functools
import os
from pathlib import Path

from dam.errors import FormatError
from dam.speech.aligner import Aligner, read_transcript

__all__ = ["AUDIO_SUFFIXES", "TRANSCRIPT_SUFFIXES", "batch_items", "align_item"]


#: Audio files a folder may hold, and the transcripts that may sit beside them (same stem).
AUDIO_SUFFIXES = (".wav", ".flac", ".ogg", ".raw", ".pcm")


TRANSCRIPT_SUFFIXES = (".txt", ".lab")


def batch_items(folder: str | os.PathLike, out: str | os.PathLike) -> list:
    """One :class:`crossmap.batch.Item` per audio file of ``folder``: input ``(audio, transcript)``
    (the transcript is the same stem's ``.txt`` or ``.lab``; without one, ``(audio,)`` and the words
    are recognized), output ``out/<stem>.TextGrid``."""
    from crossmap.batch import Item

    folder = Path(folder)
    if not folder.is_dir():
        raise FormatError(folder, "not a folder of recordings")
    audio = sorted(p for p in folder.iterdir() if p.suffix.lower() in AUDIO_SUFFIXES and p.is_file())
    if not audio:
        raise FormatError(folder, f"no audio files ({' '.join(AUDIO_SUFFIXES)})")
    items = []
    for a in audio:
        text = next((t for t in map(a.with_suffix, TRANSCRIPT_SUFFIXES) if t.is_file()), None)
        items.append(Item((a,) if text is None else (a, text), Path(out) / f"{a.stem}.TextGrid"))
    return items


@functools.lru_cache(maxsize=4)
def _worker_aligner(lexicon: str | None) -> "Aligner":
    """One aligner per process and lexicon: a batch worker loads the models once."""
    return Aligner(lexicon=lexicon)


def align_item(item, lexicon: str | None = None) -> Path:
    """Batch task: align ``item.input`` (audio[, transcript]) and write ``item.output`` (TextGrid)."""
    from crossmap.io import save

    audio, *text = item.input
    result = _worker_aligner(None if lexicon is None else str(lexicon)).align(
        audio, read_transcript(text[0]) if text else None)
    save(result, item.output, format="textgrid")
    return item.output
