"""Example data for the lip-sync notebooks: the recorded sentence, and corpora of the virtual actor.

:func:`recorded_sentence` is real audio to align (a synthesized voice, with its transcript written
the way people write: an abbreviation, a currency, a year) and the synthesizer's own phone
segments as ground truth; :func:`dam.actor.write_corpus` makes a corpus of the virtual actor
(``dam corpus`` does the same from a shell). Cross-mapping's examples are :mod:`crossmap.examples`.
"""

from __future__ import annotations

from importlib import resources
from pathlib import Path

__all__ = ["recorded_sentence"]


def recorded_sentence() -> tuple[Path, str]:
    """The bundled recording (``dashwood.wav``, 16 kHz mono) and its transcript.

    Its ground-truth phone segments are ``dashwood.phones.tsv`` beside it (start, end, ARPAbet);
    ``make_dashwood.sh`` there regenerates all three.
    """
    folder = Path(str(resources.files("dam") / "data" / "speech"))
    return folder / "dashwood.wav", (folder / "dashwood.txt").read_text(encoding="utf-8").strip()
