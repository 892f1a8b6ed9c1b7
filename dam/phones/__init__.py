"""Phones: the ARPAbet set with silence and its viseme classes (:mod:`~dam.phones.arpabet`), words to
phones (:mod:`~dam.phones.lexicon`), and :class:`~dam.phones.alignment.Alignment`, timed phones and
words with their TextGrid files (:mod:`~dam.phones.alignment`, registered as a crossmap format)."""

from dam.phones.alignment import Alignment, Interval, read_textgrid, write_textgrid
from dam.phones.arpabet import BILABIALS, PHONES, SIL, VISEME_CLASS, normalize_phone

__all__ = ["Alignment", "Interval", "read_textgrid", "write_textgrid", "PHONES", "SIL", "BILABIALS", "VISEME_CLASS",
           "normalize_phone"]
