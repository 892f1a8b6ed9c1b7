"""Sentences to timed phones: the virtual actor's sentence set and its duration model.

Step 1 of a take (:mod:`dam.actor.takes`): an original sentence (``dam/data/sentences.txt``) ->
words -> CMUdict phones with stress -> durations from a phone-class duration model (class means,
stress, per-take speaking rate, phrase-final lengthening, log-normal variation) with silences at
the ends and at commas. :mod:`dam.actor.prosody` reads the same phrases and timing.
"""

from __future__ import annotations

import re
from importlib import resources

import numpy as np

from dam.phones.alignment import Alignment
from dam.phones.arpabet import BILABIALS, PHONE_CLASS, SIL, split_stress
from dam.phones.lexicon import Lexicon

__all__ = ["load_sentences", "split_phrases", "time_phones"]

# Duration model (seconds). Class means are typical of careful read English (~11 phones/s).
CLASS_MEAN = {"vowel": 0.095, "diphthong": 0.155, "stop": 0.085, "affricate": 0.110, "fricative": 0.100,
              "nasal": 0.072, "approximant": 0.068}
PHONE_MEAN = {"DH": 0.050, "HH": 0.060, "ZH": 0.095, "NG": 0.082}
STRESS_FACTOR = {0: 0.7, 1: 1.25, 2: 1.0}
RATE_SIGMA, PHONE_SIGMA = 0.08, 0.20
PHRASE_FINAL = 1.5          # lengthening of the last syllable before a pause
MIN_DURATION, MIN_BILABIAL = 0.035, 0.050
LEAD_SIL, TAIL_SIL, COMMA_SIL = (0.35, 0.60), (0.40, 0.70), (0.15, 0.35)


def load_sentences() -> list[str]:
    """The project's original sentence set, in file order."""
    text = resources.files("dam").joinpath("data/sentences.txt").read_text(encoding="utf-8")
    return [line.strip() for line in text.splitlines() if line.strip() and not line.startswith("#")]


def split_phrases(sentence: str) -> list[list[str]]:
    """Words grouped into phrases (split at , ; : . ? !)."""
    out = []
    for chunk in re.split(r"[,;:.?!]+", sentence):
        words = re.findall(r"[A-Za-z']+", chunk)
        if words:
            out.append(words)
    return out


def time_phones(sentence: str, lexicon: Lexicon, rng: np.random.Generator) -> Alignment:
    """Words and phones of ``sentence`` with durations drawn from the duration model."""
    phrases = split_phrases(sentence)
    prons = lexicon.words_to_phones([w for ph in phrases for w in ph])
    rate = np.exp(RATE_SIGMA * rng.standard_normal())
    phones, words = [], []
    t = rng.uniform(*LEAD_SIL)
    phones.append((0.0, t, SIL))
    k = 0
    for n_phrase, phrase in enumerate(phrases):
        for n_word, word in enumerate(phrase):
            pron = prons[k]
            k += 1
            last_vowel = max((i for i, p in enumerate(pron) if split_stress(p)[1] is not None), default=0)
            w0 = t
            for i, p in enumerate(pron):
                base, stress = split_stress(p)
                d = PHONE_MEAN.get(base, CLASS_MEAN[PHONE_CLASS[base]])
                d *= STRESS_FACTOR.get(stress, 1.0) * rate * np.exp(PHONE_SIGMA * rng.standard_normal())
                if n_word == len(phrase) - 1 and i >= last_vowel:
                    d *= PHRASE_FINAL
                d = max(d, MIN_BILABIAL if base in BILABIALS else MIN_DURATION)
                phones.append((t, t + d, base))
                t += d
            words.append((w0, t, word.lower()))
        pause = rng.uniform(*(TAIL_SIL if n_phrase == len(phrases) - 1 else COMMA_SIL))
        phones.append((t, t + pause, SIL))
        t += pause
    return Alignment(phones, words)
