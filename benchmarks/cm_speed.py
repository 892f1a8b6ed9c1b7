"""Cohen-Massaro's fit: early stopping against the former settings, held-out error and CPU in one run.

The default corpus's 80 training takes (60 fps), three controls (jawOpen, mouthClose, mouthSmile_L:
an open, a closing and a slow control), scored on its 20 test takes (NRMSE on speech frames).
Each row is (lsmr iterations per trust-region step, function evaluations per control); the first
is the former default (30, 100).

    .venv/bin/dam corpus --out /tmp/c100 --takes 100 --seed 0 --quiet
    OMP_NUM_THREADS=1 .venv/bin/python benchmarks/cm_speed.py /tmp/c100
"""

import os

for _var in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ[_var] = "1"

import sys  # noqa: E402
import time  # noqa: E402
import warnings  # noqa: E402

import numpy as np  # noqa: E402

import dam.baselines.cohen_massaro as CM  # noqa: E402
from dam.corpus import read_corpus  # noqa: E402
from dam.evaluate.metrics import score  # noqa: E402

CONTROLS = ["jawOpen", "mouthClose", "mouthSmile_L"]
SETTINGS = [(30, 100), (5, 10)]


def main():
    warnings.simplefilter("ignore")
    corpus = read_corpus(sys.argv[1])
    train, test = corpus.pairs("train"), corpus.pairs("test")
    aligns, curves = [a for a, _ in train], [c.select(CONTROLS) for _, c in train]
    base = None
    print(f"{len(curves)} training takes, {len(test)} test takes, controls {', '.join(CONTROLS)}")
    for lsmr, nfev in SETTINGS:
        CM._LSMR_ITER = lsmr
        t0 = time.process_time()
        est = CM.CohenMassaro(max_nfev=nfev).fit(aligns, curves)
        cpu = time.process_time() - t0
        pred = [est.predict(a, c.fps) for a, c in test]
        m = score([c.select(CONTROLS) for _, c in test], pred, [a for a, _ in test])
        base = base or cpu
        print(f"lsmr {lsmr:>2}, max_nfev {nfev:>3}: NRMSE {np.round(m.nrmse, 4)} mean {np.mean(m.nrmse):.4f}; "
              f"CPU {cpu:6.1f} s ({cpu / base:.3f} of the first)", flush=True)


if __name__ == "__main__":
    main()
