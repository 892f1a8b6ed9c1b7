"""DAM against phone-mean, MMM and Cohen-Massaro at training sizes of 5 to 80 takes, clean and with
aligner-like boundary error.

The same test takes (the corpus's test split) for every method and size; training on the first
``n`` takes of the train split. "jitter" moves every interior phone boundary of the training *and*
test alignments by a Gaussian of ``--jitter`` seconds (default 0.03, kept ordered, phones at least
10 ms), as a forced aligner's error does: the curves stay the truth. Scores on speech frames, curves
clipped to tilly's ranges, closure of bilabials on tilly's lips (the truth's own rate is printed:
with jitter, intervals move off the closures). Fit times are CPU seconds.

    .venv/bin/dam corpus --out /tmp/c25 --takes 100 --seed 0 --fps 25 --quiet
    OMP_NUM_THREADS=1 .venv/bin/python benchmarks/dam_generalize.py /tmp/c25 [--sizes 5 10 20 40 80]
"""

import os

for _var in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ[_var] = "1"

import argparse  # noqa: E402
import time  # noqa: E402
import warnings  # noqa: E402

import numpy as np  # noqa: E402

from crossmap.characters import load_character  # noqa: E402
from crossmap.curves import Curves  # noqa: E402
from dam.alignment import Alignment  # noqa: E402
from dam.baselines import MMM, CohenMassaro, _phone_stats  # noqa: E402
from dam.corpus import read_corpus  # noqa: E402
from dam.metrics import score  # noqa: E402
from dam.model import DAM  # noqa: E402
from dam.shrinkage import frame_phones  # noqa: E402
from dam.synth import phone_indices  # noqa: E402

#: The DAM before issue 15: DESIGN.md's starting point (exponent 2, U = 1, up to 3 modes, cut-off
#: 1e-6), without shrinkage or a prior on σ.
UNREGULARIZED = dict(max_modes=3, exponent=2.0, clamp=1.0, cutoff=1e-6, shrink_level=0.0, shrink_shape=0.0,
                     sigma_prior=0.0)


class PhoneMean:
    """Each frame the mean of its phone over the training frames (the floor of DESIGN.md section 4)."""

    def fit(self, curves, alignments):
        self.phones_ = tuple(sorted({p for a in alignments for p in a.labels}))
        self.mean_, _, self.counts_, _, _ = _phone_stats(curves, alignments, self.phones_)
        self.names_ = curves[0].names
        return self

    def predict(self, alignment, fps, rig=None):
        idx, _ = phone_indices(self.phones_, self.counts_, alignment.labels)
        times = np.arange(int(np.floor(alignment.end * fps + 1e-9)) + 1) / fps
        return Curves(self.mean_[idx[frame_phones(times, alignment.starts)]], self.names_, fps)


def jittered(alignment, sd, rng):
    """The alignment with every interior boundary moved by N(0, sd²), kept ordered (phones >= 10 ms)."""
    b = np.r_[alignment.starts, alignment.end]
    b[1:-1] += rng.normal(0.0, sd, len(b) - 2)
    for i in range(1, len(b) - 1):
        b[i] = max(b[i], b[i - 1] + 0.01)
    for i in range(len(b) - 2, 0, -1):
        b[i] = min(b[i], b[i + 1] - 0.01)
    return Alignment([(b[j], b[j + 1], lab) for j, lab in enumerate(alignment.labels)])


def animeme_excursions(model, lo=-0.25, hi=1.25):
    """Fraction of (unit, control) animemes leaving [lo, hi] on their own phone (u in [0, 1]) and
    the extremes: compensating basis functions rather than mouth shapes, where they are many."""
    from dam import dominance as dm

    u = np.linspace(0.0, 1.0, 41)
    A = dm.animeme(u[None, None, :], model.coef[:, :, None, :].repeat(len(u), axis=2), clamp=model.settings["clamp"])
    out = (A.min(axis=2) < lo) | (A.max(axis=2) > hi)
    return float(out.mean()), float(A.min()), float(A.max())


def methods():
    return {"phone-mean": PhoneMean, "MMM": MMM, "Cohen-Massaro": CohenMassaro, "DAM": DAM,
            "DAM before": lambda: DAM(**UNREGULARIZED)}


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("corpus")
    ap.add_argument("--sizes", type=int, nargs="+", default=[5, 10, 20, 40, 80])
    ap.add_argument("--jitter", type=float, default=0.03)
    ap.add_argument("--conditions", nargs="+", default=["clean", "jitter"])
    ap.add_argument("--methods", nargs="+", default=list(methods()))
    args = ap.parse_args()
    warnings.simplefilter("ignore")
    corpus = read_corpus(args.corpus)
    train_all, test = corpus.pairs("train"), corpus.pairs("test")
    tilly = load_character("tilly")
    print(f"corpus {args.corpus}: {len(train_all)} train takes, {len(test)} test takes, {corpus.fps:g} fps")
    for condition in args.conditions:
        rng = np.random.default_rng(0)
        if condition == "jitter":
            train = [(c, jittered(a, args.jitter, rng)) for c, a in train_all]
            tests = [(c, jittered(a, args.jitter, rng)) for c, a in test]
        else:
            train, tests = train_all, test
        truth = score([c for c, _ in tests], [c for c, _ in tests], [a for _, a in tests], rig=tilly)
        print(f"\n## {condition}" + (f" (boundary sd {args.jitter * 1000:g} ms)" if condition == "jitter" else "")
              + f"; truth's closure {100 * truth.closure_rate:.1f}%")
        print(f"{'takes':>5} {'minutes':>7}  " + "  ".join(f"{m:>22}" for m in args.methods)
              + "   DAM / best baseline")
        for n in args.sizes:
            sub = train[:n]
            minutes = sum(a.end - a.phones[0].start for _, a in sub) / 60
            cells, nrmse, fitted = [], {}, {}
            for name in args.methods:
                t0 = time.process_time()
                est = methods()[name]().fit([c for c, _ in sub], [a for _, a in sub])
                secs = time.process_time() - t0
                fitted[name] = est
                pred = [est.predict(a, c.fps, rig=tilly) for c, a in tests]
                m = score([c for c, _ in tests], pred, [a for _, a in tests], rig=tilly).mean()
                nrmse[name] = m["nrmse"]
                cells.append(f"{m['nrmse']:.4f} {100 * m['closure_rate']:5.1f}% {secs:5.1f}s")
            best = min(v for k, v in nrmse.items() if k in ("phone-mean", "MMM", "Cohen-Massaro"))
            ratio = f"{nrmse['DAM'] / best:.3f}" if "DAM" in nrmse else "-"
            print(f"{n:>5} {minutes:7.2f}  " + "  ".join(f"{c:>22}" for c in cells) + f"   {ratio}", flush=True)
        for name, est in fitted.items():
            if name.startswith("DAM"):
                frac, low, high = animeme_excursions(est.model_)
                print(f"{name} at {n} takes: {100 * frac:.1f}% of the animemes leave [-0.25, 1.25] on their own "
                      f"phone (extremes {low:.2f}, {high:.2f})")
    print("\ncells: test NRMSE, bilabial closure, fit CPU seconds")


if __name__ == "__main__":
    main()
