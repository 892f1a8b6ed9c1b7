"""The measurement channel: what a user's capture and aligner make of the virtual actor's takes.

The truth (``<id>.truth.csv``, ``<id>.TextGrid``) is what methods are scored against; the channel
makes the data a user would train on, written beside it per take:

- ``<id>.tracked.c3d``: the capture as a **video face tracker** delivers it: the optical markers
  plus tracker noise and lost frames.

  *Noise*: per marker and axis, a first-order autoregressive (Ornstein–Uhlenbeck) process of RMS
  ``tracker_noise`` mm and correlation time ``TRACKER_TAU`` = 0.1 s: a Lorentzian spectrum, flat
  below its corner ``1 / (2π τ)`` ≈ 1.6 Hz and falling as ``1/f²`` above. Landmark errors are
  correlated from frame to frame because the image a landmark is fitted to changes slowly and
  trackers filter their output over time (Kalman or one-euro filters), which moves the jitter
  into the band lip motion lives in (1–8 Hz), where no smoothing can remove it without removing
  speech. It is isotropic (a monocular tracker's depth is usually worse: not modelled).

  *Lost frames*: runs of frames where every marker is NaN, as a tracker loses the face (motion
  blur, a hand, a head turn) and finds it again: run lengths uniform in ``LOST_RUN_S`` = 0.1–0.5 s,
  a Poisson number of runs placed at random, about ``lost_frames`` of the frames on average.
- ``<id>.measured.csv``: the character's curves **measured** from that capture as a user's are:
  retargeted by :class:`crossmap.mapper.CrossMapper` (``measure="trained"``: the trained route
  fitted on the training takes' tracked captures and truth curves, as the demo does;
  ``"key-face"``: the key-face route from ``keys.c3d``/``keys.json``, which uses no truth curves at
  all). Where the tracker lost the face, crossmap's temporal solve bridges the gap with a smooth
  guess, as ``crossmap retarget`` does for a user (:class:`crossmap.Curves` holds no NaN); the
  manifest lists those frames per take (``lost_frames``: ``[[first, last], ...]``) so a trainer
  can leave them out.
- ``<id>.aligned.TextGrid``: the phones as a **forced aligner** finds them:

  *Boundary error*: every interior boundary moves by a Laplace draw of mean absolute error
  ``aligner_error`` ms (heavy-tailed: most boundaries near, a few far, as aligners err), then
  snaps to pocketsphinx's 10 ms frames with phones of at least 30 ms (its three-state HMMs:
  the shortest phone in its reference alignments, ``../shared/external/speech/pocketsphinx``).
  Measured (``benchmarks/aligner_error.py``): against the boundaries of synthetic speech (Festival
  HTS speaking the actor's sentences) ``dam.aligner`` errs by 10.5 ms mean absolute (median 5,
  99th percentile 68); :data:`REALISTIC`'s 25 ms assumes real recordings are about 2.5 times
  harder, an assumption, not a measurement.

  *Short pauses*: at a word boundary inside a phrase, with probability ``short_pauses``, a silence
  of 40–70 ms is split out of the neighbouring phones (from the start of the next word when it
  begins with a stop, whose closure is silent; else half from each side). In pocketsphinx's
  reference alignments of five read LibriVox sentences, 4 of 66 word boundaries (6%) hold such a
  silence, of 40, 40, 50 and 70 ms.

  *Audio-visual offset*: one constant per take, normal with standard deviation ``av_offset`` ms:
  the aligned phones are that late against the motion (sound and picture out of sync).

All the channel's randomness comes from ``default_rng([seed, 2, i])`` for take ``i``, apart from
the take's own stream, so a corpus with the channel has the same truth as one without.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass

import numpy as np

from crossmap.core.capture import Capture

from dam.errors import DamError
from dam.phones.alignment import Alignment
from dam.phones.arpabet import SIL

__all__ = ["Channel", "REALISTIC", "MEASURES", "track", "lost_frames", "align", "timing_given", "runs",
           "TRACKER_TAU", "LOST_RUN_S", "ALIGNER_FRAME", "ALIGNER_MIN_PHONE", "PAUSE_S", "STOPS"]

TRACKER_TAU = 0.1                 # s, correlation time of the tracker's jitter
LOST_RUN_S = (0.1, 0.5)           # s, length of a run of frames without the face
ALIGNER_FRAME = 0.010             # s, pocketsphinx's frame shift
ALIGNER_MIN_PHONE = 0.030         # s, three HMM states of one frame each
PAUSE_S = (0.040, 0.070)          # s, short pauses split out between words
STOPS = frozenset({"P", "B", "T", "D", "K", "G", "CH", "JH"})
MEASURES = ("trained", "key-face")


@dataclass(frozen=True)
class Channel:
    """How the takes are measured (all zero: no channel; see the module docstring).

    Parameters
    ----------
    tracker_noise : float, mm RMS per coordinate
    lost_frames : float, fraction of frames where the tracker loses the face, in [0, 0.5]
    aligner_error : float, ms, mean absolute boundary error
    short_pauses : float, probability of a short pause at a word boundary inside a phrase
    av_offset : float, ms, standard deviation of the per-take audio-visual offset
    measure : "trained" or "key-face", the retargeting route that measures the curves
    """

    tracker_noise: float = 0.0
    lost_frames: float = 0.0
    aligner_error: float = 0.0
    short_pauses: float = 0.0
    av_offset: float = 0.0
    measure: str = "trained"

    def __post_init__(self):
        for name in ("tracker_noise", "aligner_error", "av_offset"):
            v = getattr(self, name)
            if not (isinstance(v, (int, float)) and np.isfinite(v) and 0 <= v <= 1000):
                raise DamError(f"{name.replace('_', '-')} must be a number in [0, 1000], got {v!r}")
        if not (isinstance(self.lost_frames, (int, float)) and 0 <= self.lost_frames <= 0.5):
            raise DamError(f"lost-frames is a fraction in [0, 0.5], got {self.lost_frames!r}")
        if not (isinstance(self.short_pauses, (int, float)) and 0 <= self.short_pauses <= 1):
            raise DamError(f"short-pauses is a probability in [0, 1], got {self.short_pauses!r}")
        if self.measure not in MEASURES:
            raise DamError(f"measure must be one of {', '.join(MEASURES)}, got {self.measure!r}")

    @property
    def on(self) -> bool:
        """Whether any part of the channel is switched on (then the measured files are written)."""
        return any((self.tracker_noise, self.lost_frames, self.aligner_error, self.short_pauses, self.av_offset))

    def as_dict(self) -> dict:
        return asdict(self)


#: The channel ``dam corpus --channel`` switches on: a video tracker's 0.7 mm, 2% of the frames
#: lost, 25 ms mean absolute aligner error, the reference alignments' 6% short pauses, and
#: offsets of 20 ms standard deviation (about half a frame at 25 fps).
REALISTIC = Channel(tracker_noise=0.7, lost_frames=0.02, aligner_error=25.0, short_pauses=0.06, av_offset=20.0)


def _ar1(n: int, shape, fps: float, rms: float, rng) -> np.ndarray:
    """(n, *shape) stationary AR(1) noise of RMS ``rms`` and correlation time TRACKER_TAU."""
    a = np.exp(-1.0 / (fps * TRACKER_TAU))
    e = rng.standard_normal((n, *shape)) * rms * np.sqrt(1 - a * a)
    out = np.empty_like(e)
    out[0] = rng.standard_normal(shape) * rms            # start in the stationary distribution
    for i in range(1, n):
        out[i] = a * out[i - 1] + e[i]
    return out


def lost_frames(n: int, fps: float, fraction: float, rng) -> np.ndarray:
    """(n,) bool: runs of lost frames covering about ``fraction`` of ``n`` on average over takes
    (a Poisson number of runs; see the module docstring)."""
    lost = np.zeros(n, bool)
    if fraction <= 0 or n == 0:
        return lost
    lo, hi = (max(1, int(round(s * fps))) for s in LOST_RUN_S)
    for _ in range(rng.poisson(fraction * n / (0.5 * (lo + hi)))):
        length = int(rng.integers(lo, hi, endpoint=True))
        start = int(rng.integers(0, max(1, n - length)))
        lost[start:start + length] = True
    return lost


def track(capture: Capture, channel: Channel, rng) -> tuple[Capture, np.ndarray]:
    """The capture as the video tracker delivers it, and its lost frames ``(n_frames,) bool``."""
    X = capture.points.copy()
    if channel.tracker_noise > 0:
        X += _ar1(capture.n_frames, X.shape[1:], capture.fps, channel.tracker_noise, rng)
    lost = lost_frames(capture.n_frames, capture.fps, channel.lost_frames, rng)
    X[lost] = np.nan
    return Capture(X.astype(np.float32).astype(np.float64), capture.labels, capture.fps, capture.units,
                   capture.start), lost


def _word_of_phone(alignment: Alignment) -> np.ndarray:
    """(n_phones,) index of the word each phone overlaps most, -1 for phones outside words (an
    aligner's pause given back to its neighbours can push a phone's middle past its word's edge)."""
    starts, ends = alignment.starts, alignment.starts + alignment.durations
    overlap = np.array([np.minimum(ends, w.end) - np.maximum(starts, w.start) for w in alignment.words])
    if not len(overlap):
        return np.full(len(alignment), -1)
    return np.where(overlap.max(axis=0) > 1e-9, overlap.argmax(axis=0), -1)


def _split_pauses(phones: list, word: np.ndarray, probability: float, rng) -> tuple[list, list]:
    """Phones with short SIL segments split out at word boundaries between speech phones, and the
    word index of each (-1 for the pauses)."""
    out, words = [list(phones[0])], [int(word[0])]
    for j in range(1, len(phones)):
        before, after = out[-1], list(phones[j])
        inside = word[j] != word[j - 1] and min(word[j], word[j - 1]) >= 0 and SIL not in (before[2], after[2])
        if inside and rng.uniform() < probability:
            d = rng.uniform(*PAUSE_S)
            share_before = 0.0 if after[2] in STOPS else 0.5
            take_b = max(0.0, min(share_before * d, before[1] - before[0] - ALIGNER_MIN_PHONE))
            take_a = max(0.0, min(d - take_b, after[1] - after[0] - ALIGNER_MIN_PHONE))
            if take_a + take_b >= ALIGNER_MIN_PHONE:        # else the neighbours are too short to give one
                t = after[0]
                before[1], after[0] = t - take_b, t + take_a
                out.append([t - take_b, t + take_a, SIL])
                words.append(-1)
        out.append(after)
        words.append(int(word[j]))
    return [tuple(p) for p in out], words


def _jitter_boundaries(edges: np.ndarray, error_s: float, offset_s: float, rng) -> np.ndarray:
    """Interior boundaries moved by Laplace error and the offset, snapped to the aligner's frames,
    kept ALIGNER_MIN_PHONE apart (or evenly spread where the span cannot hold that); ends fixed."""
    b = edges.copy()
    inner = slice(1, len(b) - 1)
    if error_s > 0:
        b[inner] += rng.laplace(0.0, error_s, len(b) - 2)
    b[inner] += offset_s
    b[inner] = np.round(b[inner] / ALIGNER_FRAME) * ALIGNER_FRAME
    n, total = len(b) - 1, b[-1] - b[0]
    gap = min(ALIGNER_MIN_PHONE, total / n)
    # order and minimum length: a forward then a backward pass of the minimum gap
    for i in range(1, n):
        b[i] = max(b[i], b[i - 1] + gap)
    for i in range(n - 1, 0, -1):
        b[i] = min(b[i], b[i + 1] - gap)
    b[inner] = np.round(b[inner], 6)   # the frame grid without its float residue (2.1599999999999997)
    return b


def align(alignment: Alignment, channel: Channel, rng) -> tuple[Alignment, float]:
    """The alignment a forced aligner would produce, and the take's audio-visual offset (s)."""
    offset = float(rng.normal(0.0, channel.av_offset / 1000.0)) if channel.av_offset > 0 else 0.0
    phones = [(p.start, p.end, p.label) for p in alignment.phones]
    word = _word_of_phone(alignment)
    if channel.short_pauses > 0:
        phones, word = _split_pauses(phones, word, channel.short_pauses, rng)
    word = np.asarray(word)
    edges = np.array([phones[0][0]] + [p[1] for p in phones])
    moved = _jitter_boundaries(edges, channel.aligner_error / 1000.0, offset, rng)
    words = _words_over(alignment.words, word, moved)
    merged = []
    for s, e, lab in zip(moved[:-1], moved[1:], (p[2] for p in phones)):
        if merged and lab == SIL and merged[-1][2] == SIL:
            merged[-1] = (merged[-1][0], e, SIL)
        else:
            merged.append((s, e, lab))
    return Alignment(merged, words), offset


def timing_given(aligned: Alignment, channel: Channel, rng) -> Alignment:
    """A draw of the true timing given an aligner's: ``aligned``'s interior boundaries moved by a
    fresh draw of the channel's boundary error and offset, on the aligner's grid as :func:`align`
    puts them. Both errors are symmetric, so under a flat prior on the boundaries this is about
    their posterior (the grid, the shortest phone and the prior the phones' typical durations put
    on the boundaries are not symmetric about them, and are left out). The short pauses
    :func:`align` splits out must be given back first
    (:func:`dam.phones.alignment.without_short_pauses`): the truth has none."""
    offset = float(rng.normal(0.0, channel.av_offset / 1000.0)) if channel.av_offset > 0 else 0.0
    edges = np.array([aligned.phones[0].start] + [p.end for p in aligned.phones])
    moved = _jitter_boundaries(edges, channel.aligner_error / 1000.0, offset, rng)
    words = _words_over(aligned.words, _word_of_phone(aligned), moved)
    return Alignment(list(zip(moved[:-1], moved[1:], aligned.labels)), words)


def _words_over(words, word: np.ndarray, moved: np.ndarray) -> list:
    """``(start, end, word)`` of each word spanning its phones (``word``: each phone's word index)
    wherever their boundaries ``moved``; a word without phones is left out."""
    out = []
    for k, w in enumerate(words):
        mine = np.flatnonzero(word == k)
        if len(mine):
            out.append((moved[mine[0]], moved[mine[-1] + 1], w.label))
    return out


def runs(mask: np.ndarray) -> list[list[int]]:
    """``[[first, last], ...]`` (inclusive) of the True runs of a (n,) bool mask."""
    edges = np.diff(np.r_[0, mask.astype(np.int8), 0])
    return [[int(a), int(b) - 1] for a, b in zip(np.flatnonzero(edges == 1), np.flatnonzero(edges == -1))]
