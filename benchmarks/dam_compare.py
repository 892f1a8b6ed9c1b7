"""The paper's comparison on the default virtual-actor corpus: DAM vs Cohen–Massaro vs MMM.

All methods train on the 80 "train" takes (``take.truth`` curves, ``take.alignment``) and are
scored on the 20 "test" takes with :func:`dam.evaluate.compare.compare` (curves clipped to tilly's
ranges, closure rate on tilly's lips). Two DAMs: DESIGN.md's defaults, and the parameters
``benchmarks/dam_select.py`` chose on the training split (pass others as JSON). Writes the
Figure-4 plot of the first held-out sentence (jawOpen) next to this script.

    .venv/bin/python benchmarks/dam_compare.py ['{"exponent": 0.6, "clamp": 0.0, "max_modes": 1}']
"""

import os

for _var in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ[_var] = "1"

import json  # noqa: E402
import sys  # noqa: E402
import warnings  # noqa: E402
from pathlib import Path  # noqa: E402

from crossmap.characters import load_character  # noqa: E402
from dam.actor.takes import generate_takes  # noqa: E402
from dam.baselines.mmm import MMM  # noqa: E402
from dam.baselines.cohen_massaro import CohenMassaro
from dam.evaluate.compare import compare  # noqa: E402
from dam.model.dam import CV_SELECTED as SELECTED  # noqa: E402  (benchmarks/dam_select.py's choice)
from dam.model.dam import DAM  # noqa: E402



def main():
    chosen = json.loads(sys.argv[1]) if len(sys.argv) > 1 else SELECTED
    tilly, actor = load_character("tilly"), load_character("actor")
    takes = list(generate_takes(100, 0, tilly, actor))
    train = [(t.alignment, t.truth) for t, s in takes if s == "train"]
    test = [(t.alignment, t.truth) for t, s in takes if s == "test"]
    methods = {"dam": DAM(**chosen), "DAM (defaults)": DAM(), "cohen_massaro": CohenMassaro(), "mmm": MMM()}
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        c = compare(train, test, methods=methods, rig=tilly)
    print(f"train {len(train)} takes, test {len(test)} takes; DAM = DAM({chosen})\n")
    print(c.table())
    print("\nper control, NRMSE (DAM / Cohen-Massaro / MMM):")
    s = c.scores
    for k, name in enumerate(s["dam"].controls):
        row = [s[m].nrmse[k] for m in ("dam", "cohen_massaro", "mmm")]
        print(f"  {name:<16}" + " / ".join("-" if v != v else f"{v:.3f}" for v in row))
    out = Path(__file__).with_name("dam_compare.png")
    c.plot(out, take=0, methods=["dam", "cohen_massaro", "mmm"])
    print(f"\nplot: {out}")


if __name__ == "__main__":
    main()
