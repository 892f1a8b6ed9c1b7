"""Choose the DAM's hyper-parameters on the training split only (hold-out validation).

The default corpus's 80 training takes are split 60 / 20 (a fixed permutation, seed 0); every
configuration is fitted on the 60 and scored on the 20 with :func:`dam.evaluate.metrics.score`; the test
takes are never touched. The baselines are scored on the same split for reference. Prints one
line per configuration and the chosen one (lowest NRMSE, then peak error).

    .venv/bin/python benchmarks/dam_select.py
"""

import os

for _var in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ[_var] = "1"

import time  # noqa: E402
import warnings  # noqa: E402

import numpy as np  # noqa: E402

from crossmap.characters import load_character  # noqa: E402
from dam.actor.takes import generate_takes  # noqa: E402
from dam.baselines.mmm import MMM  # noqa: E402
from dam.baselines.cohen_massaro import CohenMassaro
from dam.evaluate.metrics import score  # noqa: E402
from dam.model.dam import DAM  # noqa: E402

GRID = [
    {},                                                   # DESIGN.md's defaults
    {"max_modes": 1},
    {"max_modes": 1, "clamp": 0.0},
    {"max_modes": 1, "degree": 2},
    {"max_modes": 1, "exponent": 1.0},
    {"max_modes": 1, "exponent": 1.0, "clamp": 0.0},
    {"max_modes": 3, "exponent": 1.0, "clamp": 0.0},
    {"max_modes": 1, "exponent": 1.0, "clamp": 0.0, "degree": 2},
    {"max_modes": 1, "exponent": 1.0, "clamp": 0.0, "centre": 0.4},
    {"max_modes": 1, "exponent": 0.6, "clamp": 0.0},
]


def main():
    tilly, actor = load_character("tilly"), load_character("actor")
    train = [t for t, split in generate_takes(100, 0, tilly, actor) if split == "train"]
    held = set(np.random.default_rng(0).permutation(len(train))[:20].tolist())
    fit = [t for i, t in enumerate(train) if i not in held]
    val = [t for i, t in enumerate(train) if i in held]
    print(f"hold-out validation inside the training split: fit on {len(fit)} takes, score on {len(val)}\n")
    print(f"{'configuration':<74}{'NRMSE':>7}{'corr':>7}{'peak':>8}{'closure':>9}{'fit s':>7}")
    results = []
    candidates = [("DAM", DAM, g) for g in GRID] + [("CohenMassaro", CohenMassaro, {}), ("MMM", MMM, {})]
    for name, cls, params in candidates:
        c0 = time.process_time()
        est = cls(**params).fit([t.alignment for t in fit], [t.truth for t in fit])
        secs = time.process_time() - c0
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            pred = [est.predict(t.alignment) for t in val]
        m = score([t.truth for t in val], pred, [t.alignment for t in val], rig=tilly).mean()
        label = f"{name} {params}" if params else f"{name} (defaults)"
        if name == "DAM":
            label += f" [{int(est.model_.n_modes.sum())} modes]"
            results.append((m["nrmse"], m["peak_error"], params))
        print(f"{label:<74}{m['nrmse']:7.3f}{m['correlation']:7.3f}{m['peak_error']:8.4f}"
              f"{100 * m['closure_rate']:8.1f}%{secs:7.0f}", flush=True)
    best = min(results, key=lambda r: (round(r[0], 3), r[1]))
    print(f"\nchosen DAM parameters: {best[2]} (validation NRMSE {best[0]:.3f}, peak error {best[1]:.4f})")


if __name__ == "__main__":
    main()
