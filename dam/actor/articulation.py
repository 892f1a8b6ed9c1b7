"""The virtual actor's articulation: ground truth that is *not* a DAM.

Model (parameters fixed here; later work must not tune them to favour any method):

1. **Articulators** ``ARTICULATORS``: jaw opening, lip closure, rounding/protrusion, spreading,
   upper-lip raise, lower-lip depression, labiodental lower-lip tuck, all in [0, 1] except
   closure, whose targets may lie beyond contact (see 5).
2. **Targets with constraint strengths** (``PHONE_TARGETS``): each phone sets a target and a
   strength in [0, 1] per articulator. Bilabials must close (closure strength 1); /k/, /g/, /h/
   and /ng/ barely constrain the lips. Diphthongs have two targets, one per half.
3. **Per-occurrence style** (``STYLES``): each occurrence draws one of its phone's styles (e.g. an
   emphatic, plain or reduced vowel; a pressed or light bilabial), so phones really have several
   modes, plus a small Gaussian jitter of the targets.
4. **Coarticulation by windows** (after Keating 1988): a weakly constrained phone takes the
   time-interpolated value of its strongly constrained neighbours, ``T = s·τ + (1 − s)·c``; the
   resulting step targets switch ``LEAD`` seconds early per articulator (anticipation).
5. **Dynamics**: each articulator tracks its step target through a critically damped
   second-order system ``x'' = ω²(u − x) − 2ω x'`` (``OMEGA`` per articulator), simulated at
   1 kHz, plus a small band-limited tremor. Lip closure targets for bilabials are *virtual*
   (beyond contact, as in task-dynamic models): the lips stop at contact (closure 1) and the
   excess becomes lip pressure.

:func:`to_weights` maps articulation to a rig's ARKit-named controls with a profile of gains;
the character and the actor use different profiles, so cross-mapping is not an identity.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy import signal

from dam.phones.arpabet import BILABIALS, SIL

__all__ = ["ARTICULATORS", "PHONE_TARGETS", "STYLES", "Profile", "CHARACTER_PROFILE", "ACTOR_PROFILE",
           "articulate", "to_weights", "RATE"]

ARTICULATORS = ("jaw", "close", "round", "spread", "upper", "lower", "tuck")
_A = {a: i for i, a in enumerate(ARTICULATORS)}
RATE = 1000.0                                                              # simulation rate, Hz
OMEGA = np.array([30.0, 55.0, 25.0, 25.0, 35.0, 35.0, 45.0])              # rad/s per articulator
LEAD = np.array([0.025, 0.035, 0.060, 0.040, 0.030, 0.030, 0.035])        # s of anticipation
REST = np.array([0.03, 1.02, 0.0, 0.0, 0.0, 0.0, 0.0])                    # silence posture
TREMOR = np.array([0.006, 0.0, 0.006, 0.006, 0.004, 0.004, 0.003])        # tremor amplitude
JITTER = 0.05                                                             # per-occurrence target noise
WEAK = 0.12                                                               # strength of unlisted articulators


def _t(**kv) -> dict:
    """Target spec: articulator=(target, strength)."""
    return kv


_VOWEL = {
    "AA": _t(jaw=(0.75, 0.9), close=(0, 0.8), lower=(0.35, 0.6), spread=(0.1, 0.3), round=(0, 0.3)),
    "AE": _t(jaw=(0.6, 0.9), close=(0, 0.8), spread=(0.5, 0.7), lower=(0.4, 0.5), upper=(0.2, 0.4)),
    "AH": _t(jaw=(0.45, 0.8), close=(0, 0.8), lower=(0.2, 0.4)),
    "AO": _t(jaw=(0.6, 0.9), close=(0, 0.8), round=(0.55, 0.8)),
    "EH": _t(jaw=(0.45, 0.8), close=(0, 0.8), spread=(0.4, 0.6)),
    "ER": _t(jaw=(0.3, 0.6), close=(0, 0.7), round=(0.45, 0.7), upper=(0.2, 0.4)),
    "IH": _t(jaw=(0.3, 0.7), close=(0, 0.7), spread=(0.5, 0.7)),
    "IY": _t(jaw=(0.2, 0.7), close=(0, 0.7), spread=(0.8, 0.85)),
    "UH": _t(jaw=(0.3, 0.7), close=(0, 0.7), round=(0.6, 0.8)),
    "UW": _t(jaw=(0.2, 0.7), close=(0, 0.7), round=(0.9, 0.9)),
}
_DIPHTHONG = {"AW": ("AA", "UH"), "AY": ("AA", "IY"), "EY": ("EH", "IY"), "OW": ("AO", "UW"), "OY": ("AO", "IY")}
_CONSONANT = {
    **{p: _t(close=(1.5, 1.0), jaw=(0.15, 0.4)) for p in BILABIALS},
    **{p: _t(tuck=(1.0, 0.95), jaw=(0.15, 0.5), upper=(0.25, 0.5), close=(0, 0.6)) for p in ("F", "V")},
    **{p: _t(jaw=(0.25, 0.5), lower=(0.2, 0.4), close=(0, 0.6)) for p in ("TH", "DH")},
    **{p: _t(jaw=(0.2, 0.5), close=(0, 0.5)) for p in ("T", "D", "N", "L")},
    **{p: _t(jaw=(0.1, 0.7), spread=(0.3, 0.4), close=(0, 0.6)) for p in ("S", "Z")},
    **{p: _t(round=(0.55, 0.75), jaw=(0.15, 0.6), upper=(0.3, 0.5), lower=(0.2, 0.4), close=(0, 0.7))
       for p in ("SH", "ZH", "CH", "JH")},
    "R": _t(round=(0.45, 0.6), jaw=(0.2, 0.4), close=(0, 0.5)),
    "W": _t(round=(1.0, 0.95), jaw=(0.1, 0.5), close=(0, 0.6)),
    "Y": _t(spread=(0.6, 0.6), jaw=(0.15, 0.5), close=(0, 0.5)),
    **{p: _t(jaw=(0.3, 0.2), close=(0, 0.3)) for p in ("K", "G", "NG", "HH")},
    # Silence is the rest posture, held firmly: lips at light contact, everything else relaxed.
    # Speech is anticipated out of silence by LEAD and the dynamics only.
    SIL: _t(close=(1.02, 0.6), jaw=(0.03, 0.8), round=(0, 0.8), spread=(0, 0.8), upper=(0, 0.8),
            lower=(0, 0.8), tuck=(0, 0.8)),
}


def _table(spec: dict) -> tuple[np.ndarray, np.ndarray]:
    tau, s = np.zeros(len(ARTICULATORS)), np.full(len(ARTICULATORS), WEAK)
    for name, (t, st) in spec.items():
        tau[_A[name]], s[_A[name]] = t, st
    return tau, s


#: phone -> list of (targets (n_art,), strengths (n_art,)), one entry per part (two for diphthongs)
PHONE_TARGETS = {p: [_table(v)] for p, v in {**_VOWEL, **_CONSONANT}.items()}
PHONE_TARGETS |= {p: [_table(_VOWEL[a]), _table(_VOWEL[b])] for p, (a, b) in _DIPHTHONG.items()}


@dataclass(frozen=True)
class Style:
    """A per-occurrence variant: target multipliers per articulator, and its probability."""

    name: str
    p: float
    scale: dict


_VOWEL_STYLES = [Style("emphatic", 0.35, {"jaw": 1.3, "spread": 1.3, "round": 1.2, "lower": 1.4}),
                 Style("plain", 0.35, {}),
                 Style("reduced", 0.30, {"jaw": 0.5, "spread": 0.45, "round": 0.5, "lower": 0.4, "upper": 0.5})]
STYLES = {
    **{p: _VOWEL_STYLES for p in list(_VOWEL) + list(_DIPHTHONG)},
    **{p: [Style("pressed", 0.5, {"close": 1.3}), Style("light", 0.5, {"close": 0.85, "jaw": 0.6})]
       for p in BILABIALS},
    **{p: [Style("tucked", 0.55, {}), Style("light", 0.45, {"tuck": 0.55, "upper": 1.8})] for p in ("F", "V")},
    **{p: [Style("protruded", 0.5, {"round": 1.35}), Style("flat", 0.5, {"round": 0.4, "upper": 0.6})]
       for p in ("SH", "ZH", "CH", "JH", "W", "R")},
}


def _occurrence_targets(phones, rng, given=None) -> tuple[list[tuple[np.ndarray, np.ndarray]], list[str]]:
    """Targets and strengths per phone part, with style and jitter drawn per occurrence.

    ``given`` (one style name per phone, :mod:`dam.actor.prosody`) replaces the random styles.
    Returns the parts and the style name of each phone ("" for phones without styles).
    """
    parts, chosen = [], []
    for j, p in enumerate(phones):
        styles = STYLES.get(p)
        scale = np.ones(len(ARTICULATORS))
        chosen.append("")
        if styles:
            style = (styles[rng.choice(len(styles), p=[s.p for s in styles])] if given is None
                     else next(s for s in styles if s.name == given[j]))
            chosen[-1] = style.name
            for name, f in style.scale.items():
                scale[_A[name]] = f
        # (drawn for silence too, so every phone consumes the same random numbers)
        jitter = 1 + (0.0 if p == SIL else JITTER) * rng.standard_normal(len(ARTICULATORS))
        for tau, s in PHONE_TARGETS[p]:
            t = tau * scale * jitter
            if p in BILABIALS:
                t[_A["close"]] = max(t[_A["close"]], 1.2)  # a bilabial's virtual target is past contact
            parts.append((np.clip(t, 0, 2.5), s))
    return parts, chosen


def _window_targets(centres, tau, strength) -> np.ndarray:
    """Keating-style windows: T = s·τ + (1 − s)·(interpolation between strong neighbours).

    centres (n_parts,), tau and strength (n_parts, n_art) -> (n_parts, n_art)
    """
    T = np.empty_like(tau)
    for a in range(tau.shape[1]):
        anchors = np.flatnonzero(strength[:, a] >= 0.5)
        if len(anchors):
            context = np.interp(centres, centres[anchors], tau[anchors, a])
        else:
            context = np.full(len(centres), REST[a])
        T[:, a] = strength[:, a] * tau[:, a] + (1 - strength[:, a]) * context
    return T


# Zero-order-hold discretizations at RATE of x'' = w^2 (u - x) - 2 w x' and of the tremor band.
_TRACKERS = [signal.cont2discrete(([w * w], [1, 2 * w, w * w]), 1 / RATE, method="zoh")[:2] for w in OMEGA]
_TREMOR_BAND = signal.butter(2, [2 / (RATE / 2), 8 / (RATE / 2)], btype="band")


def _second_order(u: np.ndarray, x0: np.ndarray) -> np.ndarray:
    """Critically damped tracking of step targets ``u (n, n_art)`` sampled at RATE, from rest x0."""
    out = np.empty_like(u)
    for a, (num, den) in enumerate(_TRACKERS):
        out[:, a] = x0[a] + signal.lfilter(num.ravel(), den, u[:, a] - x0[a])
    return out


def _tremor(n: int, rng) -> np.ndarray:
    """Band-limited (about 2-8 Hz) noise of unit RMS per articulator, (n, n_art)."""
    warmup = 2000  # samples dropped while the band-pass filter settles
    noise = signal.lfilter(*_TREMOR_BAND, rng.standard_normal((n + warmup, len(ARTICULATORS))), axis=0)[warmup:]
    return noise / noise.std(axis=0, keepdims=True)


def articulate(phones, starts, ends, rng: np.random.Generator, styles=None):
    """Articulator trajectories for one utterance.

    Parameters
    ----------
    phones : sequence of str (ARPAbet without stress, or SIL), length n_phones
    starts, ends : (n_phones,) float, seconds; contiguous
    rng : numpy Generator (all randomness of the take comes from it)
    styles : sequence of str, optional
        The style of each phone (names from ``STYLES``, "" for phones without); default drawn at random.

    Returns
    -------
    t : (n_samples,) float64, seconds at RATE
    X : (n_samples, n_art) float64 in [0, 1]; closure stops at contact (1)
    pressure : (n_samples,) float64, the closure excess beyond contact
    styles : list of str, the style drawn for each phone ("" where the phone has none), the
        ground truth of its mode
    """
    parts, styles = _occurrence_targets(phones, rng, styles)
    p_start, p_end = [], []
    for p, s, e in zip(phones, starts, ends):
        k = len(PHONE_TARGETS[p])
        edges = np.linspace(s, e, k + 1)
        p_start += list(edges[:-1])
        p_end += list(edges[1:])
    p_start, p_end = np.array(p_start), np.array(p_end)
    tau = np.stack([t for t, _ in parts])
    strength = np.stack([s for _, s in parts])
    T = _window_targets(0.5 * (p_start + p_end), tau, strength)

    t = np.arange(int(np.ceil(ends[-1] * RATE)) + 1) / RATE
    u = np.empty((len(t), len(ARTICULATORS)))
    for a in range(len(ARTICULATORS)):
        idx = np.searchsorted(p_start - LEAD[a], t, side="right") - 1
        u[:, a] = T[np.clip(idx, 0, len(T) - 1), a]
    X = _second_order(u, REST) + TREMOR * _tremor(len(t), rng)
    pressure = np.clip(X[:, _A["close"]] - 1.0, 0, None)
    return t, np.clip(X, 0, 1), pressure, styles


@dataclass(frozen=True)
class Profile:
    """Gains (and a jaw exponent) from articulation to one face's controls."""

    jaw: float = 1.0
    jaw_power: float = 1.0
    round: float = 1.0
    funnel: float = 0.8
    spread: float = 0.9
    stretch: float = 0.35
    upper: float = 0.8
    lower: float = 0.9
    press: float = 1.0
    tuck: float = 0.9
    asymmetry: float = 0.04


CHARACTER_PROFILE = Profile()
#: The actor's own face: a bigger jaw, less spreading, more protrusion, a nonlinear jaw.
ACTOR_PROFILE = Profile(jaw=0.85, jaw_power=1.25, round=1.1, funnel=0.9, spread=0.75, stretch=0.5,
                        upper=0.9, lower=0.75, press=0.8, tuck=1.0, asymmetry=0.08)


def to_weights(X: np.ndarray, pressure: np.ndarray, names, profile: Profile = CHARACTER_PROFILE) -> np.ndarray:
    """Map articulation to a rig's controls.

    Parameters
    ----------
    X : (n, n_art) articulation, pressure : (n,) lip pressure beyond contact
    names : control names of the rig (ARKit-style); those the model does not drive stay 0, and a
        one-sided control (``mouthUpperUp_L``, as ICT-FaceKit splits them) takes its sideless drive
    profile : gains of this face

    Returns
    -------
    w : (n, len(names)) float64 in [0, 1]
    """
    g = profile
    jaw, close, rnd, spread, upper, lower, tuck = X.T
    opening = 1 - close
    press = np.clip(pressure / 0.5, 0, 1)
    j = g.jaw * jaw ** g.jaw_power
    drive = {
        "jawOpen": j,
        "mouthClose": j * close,                    # meets the lips exactly halfway at contact
        "mouthPucker": g.round * rnd,
        "mouthFunnel": g.funnel * rnd * np.clip(2 * jaw, 0, 1) * opening,
        "mouthSmile_L": g.spread * spread * (1 + g.asymmetry),
        "mouthSmile_R": g.spread * spread * (1 - g.asymmetry),
        "mouthStretch_L": g.stretch * spread * jaw * (1 + g.asymmetry),
        "mouthStretch_R": g.stretch * spread * jaw * (1 - g.asymmetry),
        "mouthUpperUp": g.upper * upper * opening,
        "mouthLowerDown": g.lower * lower * opening,
        "mouthPress": g.press * press,
        "mouthRollLower": g.tuck * tuck * opening,
        "mouthShrugLower": 0.4 * g.tuck * tuck * opening,
        "jawForward": 0.25 * g.tuck * tuck * opening,
        "cheekPuff": 0.3 * g.press * press,
    }
    if "mouthRollLower" not in names:  # a rig without the roll tucks the lower lip by pressing
        drive["mouthPress"] = np.maximum(drive["mouthPress"], 0.6 * g.tuck * tuck)
    w = np.zeros((len(X), len(names)))
    for k, name in enumerate(names):
        source = name if name in drive else name[:-2] if name.endswith(("_L", "_R")) else None
        if source in drive:
            w[:, k] = drive[source]
    return np.clip(w, 0, 1)
