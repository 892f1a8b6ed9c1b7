"""Synthesis cost of the dominance magnitudes: the default DAM (magnitudes on) against the same
DAM without them, in one run, on one long phone sequence.

Both are trained on the first ``--takes`` training takes of a corpus folder (``dam corpus``),
with the prior on σ given (``--sigma-prior``, so no refitted folds: only synthesis is measured);
the sequence is the corpus's test alignments laid end to end until it has ``--phones`` phones,
synthesized at 60 fps (A* included), best of ``--repeat`` CPU times. Prints µs per phoneme and
the ratio. One BLAS thread.

    python benchmarks/bench_magnitude_synth.py CORPUS [--takes 10] [--phones 10000]
"""

import os

os.environ.setdefault("OMP_NUM_THREADS", "1")

import argparse  # noqa: E402
import time  # noqa: E402
import warnings  # noqa: E402

import numpy as np  # noqa: E402


def long_alignment(alignments, n_phones: int):
    from dam.phones.alignment import Alignment

    rows, t = [], 0.0
    while len(rows) < n_phones:
        for a in alignments:
            t0 = a.phones[0].start
            rows += [(t + p.start - t0, t + p.end - t0, p.label) for p in a.phones]
            t += a.end - t0
    return Alignment(rows[:n_phones])


def main(argv=None) -> int:
    from dam.corpus import read_corpus
    from dam.model.dam import DAM

    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("corpus")
    p.add_argument("--takes", type=int, default=10)
    p.add_argument("--phones", type=int, default=10000)
    p.add_argument("--sigma-prior", type=float, default=10.0)
    p.add_argument("--repeat", type=int, default=5)
    args = p.parse_args(argv)
    corpus = read_corpus(args.corpus)
    aligns, curves = zip(*corpus.pairs("train")[:args.takes])
    seq = long_alignment([a for a, _ in corpus.pairs("test")], args.phones)
    out = {}
    for label, magnitude in (("without magnitudes", False), ("with magnitudes (default)", True)):
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            est = DAM(magnitude=magnitude, sigma_prior=args.sigma_prior).fit(list(aligns), list(curves))
        est.predict(seq, 60.0)                  # compiles the kernels once
        times = []
        for _ in range(args.repeat):
            t0 = time.process_time()
            est.predict(seq, 60.0)
            times.append(time.process_time() - t0)
        out[label] = min(times) / len(seq) * 1e6
        print(f"{label:28s} {out[label]:6.2f} µs per phoneme ({len(seq)} phones, 60 fps, "
              f"{len(est.controls_)} controls)", flush=True)
    a, b = out.values()
    print(f"ratio with / without: {b / a:.3f}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
