"""Articulation styles that follow the speaker's prosody instead of chance (``dam corpus --styles context``).

By default each phone occurrence draws its style (:data:`dam.actor.articulation.STYLES`: an
emphatic, plain or reduced vowel; a pressed or light bilabial ...) at random. Real speakers
choose theirs from the prosody: stressed syllables are articulated fully, unstressed ones and
function words reduce, the nuclear accent of a phrase (its last content word) is hyperarticulated,
and fast speech undershoots. This module scores each occurrence's **prominence** from what the
text and the timing say:

- the lexical stress of its syllable (CMUdict's digits: primary +1, secondary 0, unstressed −1);
- a function word (articles, auxiliaries, pronouns, prepositions, conjunctions): −1.5, since they
  are unstressed in running speech whatever the dictionary's citation form says;
- the primary-stressed syllable of a phrase's last content word: +0.75;
- the take's speaking rate, measured as speech phones per second against 11/s (the duration
  model's mean): −0.3 per 8% faster (one standard deviation of the rate model);
- a consonant in a word's first onset +0.25, in a coda −0.25 (onsets are articulated more firmly);
- the speaker's own variation: a normal draw of standard deviation 0.6.

A consonant belongs to the syllable of the next vowel of its word, else of the previous one. The
styles of a phone are ordered from the most to the least prominent in ``STYLES``; an occurrence
takes the style whose band of prominence it falls in, the bands being set so that each style keeps
the frequency it has in the random mode over the project's sentence set (so the corpus's mix of
styles is unchanged; only its dependence on context is new). It stays a non-DAM generator:
nothing here looks at what a lip-sync model can represent.

Left out: pitch accents other than the nuclear one, focus and contrast, vowel-to-vowel
harmony, the speaker's tiredness over a session, and any link between prominence and duration
beyond the duration model's own stress and phrase-final factors.
"""

from __future__ import annotations

import functools
from dataclasses import dataclass

import numpy as np

from dam.actor.articulation import STYLES
from dam.actor.sentences import load_sentences, split_phrases, time_phones
from dam.errors import DamError
from dam.phones.arpabet import SIL, split_stress
from dam.phones.lexicon import Lexicon

__all__ = ["FUNCTION_WORDS", "Prominence", "prominence", "context_styles"]

FUNCTION_WORDS = frozenset(
    "a an the and or but nor of to in on at by for from with as into onto upon than that this these those "
    "is are was were be been being am do does did has have had can could will would shall should may might "
    "must it its he him his she her they them their we us our you your i me my there then so if".split())
STRESS_SCORE = {1: 1.0, 2: 0.0, 0: -1.0}
FUNCTION_SCORE, NUCLEAR_SCORE, RATE_SCORE, ONSET_SCORE, SPEAKER_SD = -1.5, 0.75, -0.3, 0.25, 0.6
REFERENCE_RATE, RATE_SD = 11.0, 0.08            # speech phones per second; log-rate spread of the duration model


@dataclass(frozen=True)
class Prominence:
    """The text's part of one phone's prominence (before rate and the speaker's variation)."""

    phone: str
    score: float


def prominence(sentence: str, lexicon: Lexicon) -> list[Prominence]:
    """Per phone of the sentence's timed alignment (silences included, in the order
    :func:`dam.actor.sentences.time_phones` lays them out), the text's share of its prominence."""
    phrases = split_phrases(sentence)
    prons = iter(lexicon.words_to_phones([w for ph in phrases for w in ph]))
    out = [Prominence(SIL, 0.0)]
    for phrase in phrases:
        words = [(w, next(prons)) for w in phrase]
        content = [i for i, (w, _) in enumerate(words) if w.lower() not in FUNCTION_WORDS]
        nuclear = content[-1] if content else None
        for i, (word, pron) in enumerate(words):
            split = [split_stress(p) for p in pron]
            vowels = [k for k, (_, s) in enumerate(split) if s is not None]
            function = FUNCTION_SCORE if word.lower() in FUNCTION_WORDS else 0.0
            for k, (base, stress) in enumerate(split):
                later = [v for v in vowels if v > k]
                nucleus = k if stress is not None else later[0] if later else vowels[-1] if vowels else None
                s = 0.0 if nucleus is None else STRESS_SCORE[split[nucleus][1]]
                if i == nuclear and nucleus is not None and split[nucleus][1] == 1:
                    s += NUCLEAR_SCORE
                if stress is None and vowels:
                    s += ONSET_SCORE if k < vowels[0] else -ONSET_SCORE if k > vowels[-1] else 0.0
                out.append(Prominence(base, s + function))
        out.append(Prominence(SIL, 0.0))
    return out


def _rate_score(alignment) -> float:
    speech = [p for p in alignment.phones if p.label != SIL]
    if not speech:
        return 0.0
    rate = len(speech) / sum(p.duration for p in speech)
    return RATE_SCORE * np.log(rate / REFERENCE_RATE) / RATE_SD


@functools.lru_cache(maxsize=1)
def _bands() -> dict[str, np.ndarray]:
    """Per phone with styles: the prominence thresholds between its styles, so that each style
    keeps its random-mode frequency over the project's sentence set (timed and drawn with seed 0)."""
    lexicon, rng = Lexicon(), np.random.default_rng(0)
    scores: dict[str, list] = {}
    for sentence in load_sentences():
        rate = _rate_score(time_phones(sentence, lexicon, rng))
        for p in prominence(sentence, lexicon):
            if p.phone in STYLES:
                scores.setdefault(tuple(s.name for s in STYLES[p.phone]), []).append(
                    p.score + rate + SPEAKER_SD * rng.standard_normal())
    bands = {}
    for phone, styles in STYLES.items():
        cum = np.cumsum([s.p for s in styles])[:-1]
        # the most prominent style takes the top share, so thresholds count from the top
        bands[phone] = np.quantile(scores[tuple(s.name for s in styles)], 1 - cum)
    return bands


def context_styles(sentence: str, alignment, lexicon: Lexicon, rng: np.random.Generator) -> list[str]:
    """The style of each phone of ``alignment`` (``""`` for phones without styles) from its prominence.

    Parameters
    ----------
    sentence : str, the text ``alignment`` was timed from (:func:`dam.actor.sentences.time_phones`)
    alignment : Alignment
    lexicon : Lexicon
    rng : numpy Generator, for the speaker's own variation
    """
    text = prominence(sentence, lexicon)
    if [p.phone for p in text] != alignment.labels:
        raise DamError("context styles: the alignment's phones are not those of the sentence's words")
    rate, bands = _rate_score(alignment), _bands()
    out = []
    for p in text:
        draw = SPEAKER_SD * rng.standard_normal()
        if p.phone not in STYLES:
            out.append("")
            continue
        rank = int(np.sum(p.score + rate + draw < bands[p.phone]))
        out.append(STYLES[p.phone][rank].name)
    return out
