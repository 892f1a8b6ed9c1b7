"""Write the default control prior, ``crossmap/data/actor_prior.json``, from the virtual actor.

The virtual actor's ground-truth curves of 100 takes (seed 1, so none of the default corpus'
seed-0 takes the benchmarks score on), for the controls of every shipped character and every
ARKit shape in rig spelling (``mouthSmile_L``; a one-sided control takes its sideless drive, as
``dam.actor.articulation.to_weights`` does), fitted by :func:`crossmap.solve.prior.fit_prior`.

    .venv/bin/python tools/make_prior.py
"""

from __future__ import annotations

import json
import warnings
from pathlib import Path

import numpy as np

from crossmap.characters import CHARACTERS, load_character
from crossmap.core.curves import Curves
from crossmap.io.arkit import ARKIT_NAMES, arkit_to_rig
from crossmap.solve.prior import fit_prior
from dam.actor.articulation import CHARACTER_PROFILE, articulate, to_weights
from dam.actor.takes import load_sentences, time_phones
from dam.phones.lexicon import Lexicon

ROOT = Path(__file__).resolve().parents[1]
SEED, N_TAKES, FPS = 1, 100, 60.0


def main():
    names = list(dict.fromkeys([n for c in CHARACTERS for n in load_character(c).controls]
                               + [arkit_to_rig(n) for n in ARKIT_NAMES]))
    sentences = load_sentences()
    order = np.random.default_rng(SEED).permutation(len(sentences))[:N_TAKES]
    lexicon, curves = Lexicon(), []
    for i, ss in zip(order, np.random.SeedSequence(SEED).spawn(N_TAKES)):
        rng = np.random.default_rng(ss)
        a = time_phones(sentences[i], lexicon, rng)
        t, X, pressure, _ = articulate(a.labels, a.starts, a.starts + a.durations, rng)
        frames = np.arange(int(np.floor(a.end * FPS)) + 1) / FPS
        Xf = np.column_stack([np.interp(frames, t, X[:, k]) for k in range(X.shape[1])])
        curves.append(Curves(to_weights(Xf, np.interp(frames, t, pressure), names, CHARACTER_PROFILE), names, FPS))
    prior = fit_prior(curves, source=f"the virtual actor's ground truth, {N_TAKES} takes, seed {SEED} "
                                     f"(tools/make_prior.py)")
    out = ROOT / "crossmap" / "data" / "actor_prior.json"
    out.write_text(json.dumps(prior.to_dict()) + "\n", encoding="utf-8")
    print(f"wrote {out}: {len(prior.controls)} controls, {prior.n_frames} frames")


if __name__ == "__main__":
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        main()
