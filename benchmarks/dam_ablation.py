"""What each DAM setting buys: DAM configurations against phone-mean (and optionally MMM, Cohen-Massaro)
at one training size, with or without aligner-like boundary error.

Trains on the first ``--takes`` train takes of a corpus folder and scores on its test takes
(:func:`dam.evaluate.metrics.score`, speech frames; tilly's ranges and lips unless ``--controls`` picks a
subset). ``--jitter SD`` moves every interior phone boundary of the training and test alignments by
N(0, SD²) seconds (ordered, phones >= 10 ms), the curves staying the truth: a quick stand-in for
``dam corpus --channel``'s aligner. Each ``--configs`` entry is a JSON object of DAM parameters.

    .venv/bin/dam corpus --out /tmp/c25 --takes 100 --seed 0 --fps 25 --quiet
    OMP_NUM_THREADS=1 .venv/bin/python benchmarks/dam_ablation.py /tmp/c25 --takes 10 --jitter 0.03 \\
        --configs '[{"sigma_prior": 0}, {}]'
"""

import os

for _var in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ[_var] = "1"

import argparse  # noqa: E402
import json  # noqa: E402
import time  # noqa: E402
import warnings  # noqa: E402

import numpy as np  # noqa: E402

from crossmap.characters import load_character  # noqa: E402
from dam.baselines.cohen_massaro import CohenMassaro  # noqa: E402
from dam.baselines.mmm import MMM  # noqa: E402
from dam.baselines.phone_mean import PhoneMean  # noqa: E402
from dam.corpus import read_corpus  # noqa: E402
from dam.evaluate.metrics import score  # noqa: E402
from dam.model.dam import DAM  # noqa: E402
from dam.phones.alignment import Alignment  # noqa: E402


def jittered(alignment, sd, rng):
    """The alignment with every interior boundary moved by N(0, sd²), kept ordered (phones >= 10 ms)."""
    b = np.r_[alignment.starts, alignment.end]
    b[1:-1] += rng.normal(0.0, sd, len(b) - 2)
    for i in range(1, len(b) - 1):
        b[i] = max(b[i], b[i - 1] + 0.01)
    for i in range(len(b) - 2, 0, -1):
        b[i] = min(b[i], b[i + 1] - 0.01)
    return Alignment([(b[j], b[j + 1], lab) for j, lab in enumerate(alignment.labels)])


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("corpus")
    ap.add_argument("--takes", type=int, default=0, help="training takes (default all)")
    ap.add_argument("--jitter", type=float, default=0.0, help="boundary error sd, seconds (default 0)")
    ap.add_argument("--configs", default="[{}]", help="JSON list of DAM parameter objects")
    ap.add_argument("--baselines", action="store_true", help="also MMM and Cohen-Massaro")
    ap.add_argument("--controls", help="comma-separated subset of controls (no rig then)")
    args = ap.parse_args()
    warnings.simplefilter("ignore")
    corpus = read_corpus(args.corpus)
    train, test = corpus.pairs("train"), corpus.pairs("test")
    train = train[:args.takes] if args.takes else train
    rng = np.random.default_rng(1)
    if args.jitter:
        train = [(jittered(a, args.jitter, rng), c) for a, c in train]
        test = [(jittered(a, args.jitter, rng), c) for a, c in test]
    rig = load_character("tilly")
    if args.controls:
        controls = args.controls.split(",")
        train = [(a, c.select(controls)) for a, c in train]
        test = [(a, c.select(controls)) for a, c in test]
        rig = None
    truth = score([c for _, c in test], [c for _, c in test], [a for a, _ in test], rig=rig).mean()
    print(f"{args.corpus}: {len(train)} training takes, {len(test)} test takes, jitter {args.jitter * 1000:g} ms; "
          f"truth's closure {truth['closure_rate']}")
    candidates = [("phone-mean", PhoneMean())]
    if args.baselines:
        candidates += [("MMM", MMM()), ("Cohen-Massaro", CohenMassaro())]
    candidates += [(f"DAM {json.dumps(p)}", DAM(**p)) for p in json.loads(args.configs)]
    for name, est in candidates:
        t0 = time.process_time()
        est.fit([a for a, _ in train], [c for _, c in train])
        secs = time.process_time() - t0
        pred = [est.predict(a, c.fps, rig=rig) for a, c in test]
        m = score([c for _, c in test], pred, [a for a, _ in test], rig=rig).mean()
        closure = "-" if m["closure_rate"] is None else f"{100 * m['closure_rate']:.1f}%"
        print(f"{name:64s} NRMSE {m['nrmse']:.4f}  corr {m['correlation']:.3f}  closure {closure:>6}  "
              f"fit {secs:5.1f} s", flush=True)


if __name__ == "__main__":
    main()
