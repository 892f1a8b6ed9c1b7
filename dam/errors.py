"""Exceptions raised by dam; all are :class:`crossmap.CrossmapError`, so the CLIs treat them alike."""

from crossmap.errors import CrossmapError, FormatError

__all__ = ["DamError", "LexiconError", "FormatError"]


class DamError(CrossmapError):
    """Bad input to dam."""


class LexiconError(DamError):
    """Words missing from the pronunciation lexicon; ``words`` lists them."""

    def __init__(self, words, source: str = "CMUdict"):
        self.words = list(words)
        super().__init__(f"words not in the lexicon ({source}): {', '.join(self.words)}; "
                         f"add them to a user lexicon file ('WORD  PH1 PH2 ...' per line)")
