"""The virtual actor: a synthetic speech-capture corpus with known ground truth.

No redistributable speech-capture set exists, so tests, benchmarks and the demo use this one.
A take is rendered in four steps:

1. **Text to timed phones** (:mod:`dam.actor.sentences`): an original sentence -> words ->
   CMUdict phones with stress -> durations from a phone-class duration model.
2. **Articulation** (:mod:`dam.actor.articulation`, not a DAM) at 1 kHz.
3. **Faces**: articulation -> the character's control weights (the ground-truth curves) and, with
   the actor's own gains, -> the actor face's weights -> marker sites on the actor's mesh.
4. **Capture**: rigid head motion (a few degrees, a few mm), marker noise (0.2 mm), dropouts
   (NaN runs) and, optionally, a swapped-label fault; millimetres, like optical systems.

Options: ``styles="context"`` takes each occurrence's style from the prosody
(:mod:`dam.actor.prosody`) instead of chance; a :class:`~dam.actor.channel.Channel` adds what a
user's tracker, retargeting and aligner make of each take (measured curves, aligned TextGrids,
:mod:`dam.actor.channel`) beside the untouched truth.

All randomness of take ``i`` comes from ``SeedSequence(seed).spawn(n)[i]``, so a corpus is
reproducible and every take is independent of the others.
"""

from __future__ import annotations

import json
import re
import warnings
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from scipy.spatial.transform import Rotation

from crossmap.core.capture import Capture
from crossmap.core.curves import Curves
from crossmap.io import save
from crossmap.io.atomic import atomic_dir
from crossmap.io.keys import KeyFaces
from crossmap.progress import track
from crossmap.core.rig import Rig

from dam.phones.alignment import Alignment, write_textgrid
from dam.corpus import CORPUS_FORMAT, CORPUS_VERSION
from dam.actor.articulation import ACTOR_PROFILE, CHARACTER_PROFILE, articulate, to_weights
from dam.actor.channel import Channel
from dam.actor.sentences import load_sentences, time_phones
from dam.errors import DamError
from dam.phones.lexicon import Lexicon

__all__ = ["load_sentences", "time_phones", "Take", "articulation_frames", "render_take", "key_poses", "generate_takes",
           "write_corpus", "phone_occurrences", "GENERATOR_VERSION", "STYLE_MODES", "MEASURED"]

GENERATOR_VERSION = 1
STYLE_MODES = ("random", "context")
#: suffixes of the files the measurement channel writes per take
MEASURED = {"curves": ".measured.csv", "textgrid": ".aligned.TextGrid", "capture": ".tracked.c3d"}

# Capture model
HEAD_DEG, HEAD_MM = 2.5, 3.0      # amplitude of rigid head motion
MARKER_NOISE_MM = 0.2
DROPOUT_RUNS, DROPOUT_LEN = 0.15, (3, 40)  # runs per marker per take, run length in frames
HEAD_CENTRE_MM = np.array([0.0, 1650.0, 0.0])  # where the actor's head sits in the capture volume


@dataclass
class Take:
    """One rendered utterance: text, timing, ground truth and capture."""

    id: str
    sentence: str
    alignment: Alignment
    truth: Curves        # the character's control curves
    actor: Curves        # the actor face's control curves
    capture: Capture     # labelled markers on the actor, mm
    styles: list         # style drawn per phone: the ground truth of its mode ("" = none)
    label_swaps: list    # label-swap faults in the capture (see _record), the fault's ground truth


def _smooth_motion(n: int, fps: float, amplitude: float, rng, dims: int = 3) -> np.ndarray:
    """(n, dims) sum of three random low-frequency sinusoids per dimension, peak about ``amplitude``."""
    t = np.arange(n) / fps
    out = np.zeros((n, dims))
    for d in range(dims):
        f = rng.uniform(0.08, 0.6, size=3)
        ph = rng.uniform(0, 2 * np.pi, size=3)
        a = rng.uniform(0.3, 1.0, size=3)
        out[:, d] = (a[:, None] * np.sin(2 * np.pi * f[:, None] * t + ph[:, None])).sum(axis=0)
    return amplitude * out / 2.0


def _record(sites_cm: np.ndarray, labels, fps: float, rng, label_swap: bool = False,
            dropouts: bool = True) -> tuple[Capture, list[dict]]:
    """Markers as an optical system would deliver them: moving head, noise, gaps (mm, float32).

    Returns the capture and its label-swap faults, the ground truth of the fault:
    ``[{"markers": [label_a, label_b], "frames": [first, last]}]`` (inclusive), empty without one.
    """
    n, m, _ = sites_cm.shape
    R = Rotation.from_euler("YXZ", _smooth_motion(n, fps, HEAD_DEG, rng), degrees=True).as_matrix()
    T = HEAD_CENTRE_MM + _smooth_motion(n, fps, HEAD_MM, rng)
    X = np.einsum("nij,nmj->nmi", R, sites_cm * 10.0) + T[:, None]
    X += MARKER_NOISE_MM * rng.standard_normal(X.shape)
    if dropouts:
        for _ in range(rng.poisson(DROPOUT_RUNS * m)):
            length = rng.integers(*DROPOUT_LEN, endpoint=True)
            start = rng.integers(0, max(1, n - length))
            X[start:start + length, rng.integers(m)] = np.nan
    swaps = []
    if label_swap:
        a = int(rng.integers(m - 1))
        start = int(rng.integers(0, max(1, n // 2)))
        stop = min(n, start + int(rng.integers(10, max(11, n // 3))))
        X[start:stop, [a, a + 1]] = X[start:stop, [a + 1, a]]
        swaps.append({"markers": [labels[a], labels[a + 1]], "frames": [start, stop - 1]})
    return Capture(X.astype(np.float32).astype(np.float64), labels, fps, "mm"), swaps


def articulation_frames(sentence: str, alignment: Alignment, fps: float, rng: np.random.Generator, *,
                        lexicon: Lexicon, styles="random") -> tuple[np.ndarray, np.ndarray, list[str]]:
    """The articulation of a timed sentence at the take's frames ``i / fps``.

    ``styles``: ``"random"`` or ``"context"`` as in :func:`render_take`, or a style name per phone
    (a take's ``styles``: only the target jitter and the tremor are drawn anew).
    Returns ``X (n_frames, n_art)``, ``pressure (n_frames,)`` and the style of each phone.
    """
    given = None if isinstance(styles, str) else list(styles)
    if styles == "context":
        from dam.actor.prosody import context_styles

        given = context_styles(sentence, alignment, lexicon, rng)
    t, X, pressure, chosen = articulate(alignment.labels, alignment.starts, alignment.starts + alignment.durations,
                                        rng, styles=given)
    frames = np.arange(int(np.floor(alignment.end * fps)) + 1) / fps
    Xf = np.column_stack([np.interp(frames, t, X[:, a]) for a in range(X.shape[1])])
    return Xf, np.interp(frames, t, pressure), chosen


def render_take(take_id: str, sentence: str, character: Rig, actor: Rig, rng: np.random.Generator, *,
                fps: float = 60.0, lexicon: Lexicon | None = None, label_swap: bool = False,
                styles: str = "random") -> Take:
    """Render one sentence: timed phones, ground-truth curves, actor curves and markers.

    ``styles``: ``"random"`` draws each occurrence's style, ``"context"`` takes it from the prosody
    (:func:`dam.actor.prosody.context_styles`).
    """
    lexicon = lexicon or Lexicon()
    alignment = time_phones(sentence, lexicon, rng)
    Xf, Pf, styles = articulation_frames(sentence, alignment, fps, rng, lexicon=lexicon, styles=styles)
    w_char = to_weights(Xf, Pf, character.controls, CHARACTER_PROFILE)
    w_actor = to_weights(Xf, Pf, actor.controls, ACTOR_PROFILE)
    capture, swaps = _record(actor.site_positions(w_actor), actor.sites.labels, fps, rng, label_swap=label_swap)
    return Take(take_id, sentence, alignment, Curves(w_char, character.controls, fps),
                Curves(w_actor, actor.controls, fps), capture, styles, swaps)


def performed_pose(name: str, actor: Rig) -> str | None:
    """The actor control that performs the character control ``name``: the same name, or for a
    one-sided control (``mouthUpperUp_L``) the actor's sideless one (``mouthUpperUp``); None when
    the actor has neither (an eye or brow shape the virtual actor does not perform)."""
    if name in actor.controls:
        return name
    if name.endswith(("_L", "_R")) and name[:-2] in actor.controls:
        return name[:-2]
    return None


def key_poses(character: Rig, actor: Rig, rng: np.random.Generator, *, fps: float = 60.0,
              hold: int = 20) -> tuple[Capture, KeyFaces]:
    """The actor performing the neutral and each character control at weight 1, ``hold`` frames each.

    Controls the actor cannot perform (see :func:`performed_pose`) get no key face; a warning
    names them. Returns the capture and the :class:`~crossmap.io.keys.KeyFaces` of its holds.
    """
    performed = {n: performed_pose(n, actor) for n in character.controls}
    skipped = [n for n, pose in performed.items() if pose is None]
    if len(skipped) == len(performed):
        raise DamError(f"the actor performs none of the character's controls ({', '.join(character.controls)})")
    if skipped:
        warnings.warn(f"the actor has no key pose for character controls: {', '.join(skipped)}",
                      stacklevel=2)
    names = [n for n in character.controls if performed[n] is not None]
    poses = [np.zeros(actor.n_controls)] + [actor.weights(**{performed[n]: 1.0}) for n in names]
    w = np.repeat(np.stack(poses), hold, axis=0)
    capture, _ = _record(actor.site_positions(w), actor.sites.labels, fps, rng, dropouts=False)
    ranges = [(i * hold, (i + 1) * hold - 1) for i in range(len(poses))]
    return capture, KeyFaces(ranges[0], dict(zip(names, ranges[1:])), capture="keys.c3d", fps=fps)


def _split(n_takes: int) -> int:
    """Number of training takes: 80 of the default 100, the paper's proportion."""
    return int(round(0.8 * n_takes))


def _check_options(n_takes: int, n_sentences: int, seed: int, fps: float, label_swaps: float,
                   styles: str = "random") -> None:
    if not 1 <= n_takes <= n_sentences:
        raise DamError(f"takes must be between 1 and {n_sentences} (one sentence each), got {n_takes}")
    if seed < 0:
        raise DamError(f"seed must be >= 0, got {seed}")
    if not (np.isfinite(fps) and fps > 0):
        raise DamError(f"fps must be a positive number, got {fps}")
    if not 0 <= label_swaps <= 1:
        raise DamError(f"label_swaps is a probability in [0, 1], got {label_swaps}")
    if styles not in STYLE_MODES:
        raise DamError(f"styles must be one of {', '.join(STYLE_MODES)}, got {styles!r}")


def generate_takes(n_takes: int, seed: int, character: Rig, actor: Rig, *, fps: float = 60.0,
                   label_swaps: float = 0.0, lexicon: Lexicon | None = None, styles: str = "random"):
    """``(take, split)`` pairs for ``n_takes`` sentences chosen and rendered deterministically.

    The options are checked at once; the takes are rendered lazily, one per iteration.
    """
    sentences = load_sentences()
    _check_options(n_takes, len(sentences), seed, fps, label_swaps, styles)
    order = np.random.default_rng(seed).permutation(len(sentences))[:n_takes]
    children = np.random.SeedSequence(seed).spawn(n_takes)
    n_train = _split(n_takes)
    lexicon = lexicon or Lexicon()

    def takes():
        for i, (s_idx, ss) in enumerate(zip(order, children)):
            rng = np.random.default_rng(ss)
            take = render_take(f"take{i:03d}", sentences[s_idx], character, actor, rng, fps=fps,
                               lexicon=lexicon, label_swap=bool(rng.uniform() < label_swaps), styles=styles)
            yield take, ("train" if i < n_train else "test")

    return takes()


def _write_take(folder: Path, take: Take, split: str) -> dict:
    """The take's files in ``folder``; returns its manifest entry."""
    base = folder / take.id
    save(take.capture, base.with_suffix(".c3d"))
    write_textgrid(take.alignment, base.with_suffix(".TextGrid"))
    save(take.truth, folder / f"{take.id}.truth.csv")
    save(take.actor, folder / f"{take.id}.actor.csv")
    base.with_suffix(".txt").write_text(take.sentence + "\n", encoding="utf-8")
    return {"id": take.id, "split": split, "duration_s": round(take.alignment.end, 4),
            "n_phones": len(take.alignment), "sentence": take.sentence, "styles": take.styles,
            "label_swaps": take.label_swaps}


def _write_key_poses(folder: Path, character: Rig, actor: Rig, seed: int, fps: float) -> tuple[Capture, KeyFaces]:
    """``keys.c3d`` (the actor performing each key face) and ``keys.json`` (where) in ``folder``."""
    capture, keys = key_poses(character, actor, np.random.default_rng([seed, 1]), fps=fps)
    save(capture, folder / keys.capture)
    save(keys, folder / "keys.json")
    return capture, keys


def _channel_take(folder: Path, take: Take, channel: Channel, rng) -> tuple[dict, Capture]:
    """Write the tracked capture and the aligned TextGrid of one take; returns its manifest
    additions and the tracked capture (to measure the curves from)."""
    from dam.actor import channel as ch

    tracked, lost = ch.track(take.capture, channel, rng)
    aligned, offset = ch.align(take.alignment, channel, rng)
    save(tracked, folder / f"{take.id}{MEASURED['capture']}")
    write_textgrid(aligned, folder / f"{take.id}{MEASURED['textgrid']}")
    return {"av_offset_s": round(offset, 6), "lost_frames": ch.runs(lost)}, tracked


def _write_measured(folder: Path, channel: Channel, character: Rig, tracked: dict, truth: dict, train: list,
                    keys: tuple[Capture, KeyFaces], rng) -> tuple[dict, list[str]]:
    """``<id>.measured.csv`` for every take of ``tracked``, retargeted from its tracked capture
    (see :mod:`dam.actor.channel`); the trained route learns from the ``train`` takes' truth.
    Returns each take's weight RMSE against its truth, and the retargeting's warnings."""
    from crossmap.mapper import CrossMapper

    from dam.actor.channel import track as track_capture

    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        if channel.measure == "trained":
            mapper = CrossMapper(rig=character, route="trained").fit([tracked[i] for i in train],
                                                                    [truth[i] for i in train])
        else:
            keys_capture, _ = track_capture(keys[0], Channel(tracker_noise=channel.tracker_noise), rng)
            mapper = CrossMapper(rig=character, route="key-face").fit(keys_capture, keys[1])
        errors = {}
        for take_id, capture in tracked.items():
            curves = mapper.transform(capture)
            save(curves, folder / f"{take_id}{MEASURED['curves']}")
            errors[take_id] = float(np.sqrt(np.mean((curves.values - truth[take_id].values) ** 2)))
    # one line per kind of warning: the frame numbers differ from take to take
    return errors, sorted({re.sub(r"\d+", "N", re.sub(r" \(frames [^)]*\)", "", str(w.message))) for w in caught})


def write_corpus(out: str | Path, *, n_takes: int = 100, seed: int = 0, character: Rig, actor: Rig,
                 character_name: str, actor_name: str, fps: float = 60.0, label_swaps: float = 0.0,
                 styles: str = "random", channel: Channel | None = None, progress: bool = False) -> Path:
    """Generate and write a corpus folder (replaced atomically). Returns the manifest path.

    The manifest records everything the corpus was made from (seed, rigs, fps, the label-swap
    probability and, per take, the swaps drawn), so it can be regenerated from its manifest.
    ``styles`` and ``channel`` (see the module docstring) are recorded when not the defaults; a
    corpus made with the defaults is the same, byte for byte, as before they existed.
    ``progress`` shows a bar over the takes (:func:`crossmap.progress.track`).
    """
    out = Path(out)
    channel = channel or Channel()
    it = generate_takes(n_takes, seed, character, actor, fps=fps, label_swaps=label_swaps,
                        styles=styles)  # checks options
    with atomic_dir(out, marker="manifest.json") as tmp:
        folder = tmp / "takes"
        folder.mkdir()
        takes, tracked, truth = [], {}, {}
        for i, (take, split) in enumerate(track(it, total=n_takes, desc="takes", unit="take", enabled=progress)):
            takes.append(_write_take(folder, take, split))
            if channel.on:
                extra, tracked[take.id] = _channel_take(folder, take, channel, np.random.default_rng([seed, 2, i]))
                takes[-1].update(extra)
                truth[take.id] = take.truth
        keys = _write_key_poses(tmp, character, actor, seed, fps)
        manifest = {
            "format": CORPUS_FORMAT, "format_version": CORPUS_VERSION,
            "generator": "dam.actor", "generator_version": GENERATOR_VERSION, "seed": seed,
            "character": character_name, "actor": actor_name, "fps": fps, "units": "mm",
            "label_swaps": label_swaps,
            "marker_set": list(actor.sites.labels), "controls": list(character.controls),
            "train": [t["id"] for t in takes if t["split"] == "train"],
            "test": [t["id"] for t in takes if t["split"] == "test"],
            "train_duration_s": round(sum(t["duration_s"] for t in takes if t["split"] == "train"), 3),
            "takes": takes,
        }
        if styles != "random":
            manifest["styles"] = styles
        if channel.on:
            manifest["channel"] = channel.as_dict()
            manifest["measured"] = dict(MEASURED)
            errors, manifest["measure_warnings"] = _write_measured(
                folder, channel, character, tracked, truth, manifest["train"], keys,
                np.random.default_rng([seed, 2, n_takes]))
            for entry in takes:
                entry["measured_rmse"] = round(errors[entry["id"]], 6)
            manifest["measured_rmse"] = {
                split: round(float(np.sqrt(np.mean([errors[i] ** 2 for i in manifest[split]]))), 6)
                for split in ("train", "test") if manifest[split]}
        (tmp / "manifest.json").write_text(json.dumps(manifest, indent=1), encoding="utf-8")
    return out / "manifest.json"


def phone_occurrences(takes, phone: str) -> tuple[np.ndarray, list[str]]:
    """Per-occurrence ground-truth curve of ``phone``: mean control weights over its interval.

    Parameters
    ----------
    takes : sequence of Take
    phone : ARPAbet label

    Returns
    -------
    features : (n_occurrences, n_controls) float64
    styles : list of str, the style each occurrence was drawn with
    """
    rows, styles = [], []
    for take in takes:
        times = take.truth.times
        for p, style in zip(take.alignment.phones, take.styles):
            if p.label == phone:
                inside = (times >= p.start) & (times < p.end)
                if inside.any():
                    rows.append(take.truth.values[inside].mean(axis=0))
                    styles.append(style)
    return np.asarray(rows).reshape(len(rows), -1), styles
