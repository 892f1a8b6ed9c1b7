"""Synthesis over blocks of frames (``dam.model.dominance.BLOCK``) against one pass: the same values, and
the time of each, interleaved in one process (this machine's noise at this scale is larger than the
effect from one run to the next).

    OMP_NUM_THREADS=1 taskset -c 1 .venv/bin/python benchmarks/synth_blocks.py MODEL.dam.npz CORPUS
"""

import sys
import time
import warnings
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))

from bench_dam import long_alignment  # noqa: E402

import dam.model.dominance as dm  # noqa: E402
from dam.corpus import read_corpus  # noqa: E402
from dam.model.file import load_model  # noqa: E402
from dam.synthesis.synth import synthesize  # noqa: E402

ONE_PASS = 10 ** 9
BLOCKS = (2048, 4096, 8192)


def main():
    warnings.simplefilter("ignore")
    model = load_model(sys.argv[1]).model_
    phones = long_alignment(read_corpus(sys.argv[2]).split("test"), 10_000)
    dm.BLOCK = ONE_PASS
    whole = synthesize(model, phones, 60.0).values
    for block in BLOCKS:
        dm.BLOCK = block
        same = np.array_equal(synthesize(model, phones, 60.0).values, whole)
        print(f"BLOCK {block}: {'the same values as one pass' if same else 'VALUES DIFFER'}")
    seconds = {b: [] for b in (ONE_PASS, *BLOCKS)}
    for _ in range(10):
        for block in seconds:
            dm.BLOCK = block
            t = time.process_time()
            synthesize(model, phones, 60.0)
            seconds[block].append((time.process_time() - t) / len(phones) * 1e6)
    one = np.array(seconds[ONE_PASS])
    for block, us in seconds.items():
        us = np.array(us)
        name = "one pass" if block == ONE_PASS else f"BLOCK {block}"
        print(f"{name}: median {np.median(us):.1f} us per phoneme (min {us.min():.1f}); "
              f"median of the paired ratios to one pass {np.median(us / one):.3f}")


if __name__ == "__main__":
    main()
