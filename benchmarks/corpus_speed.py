"""Time to generate the default virtual-actor corpus (100 takes, seed 0) on one core.

Two measurements in one run: rendering the takes in memory, and the full ``write_corpus`` (C3D,
TextGrid, CSV, manifest, key poses). Printed against the issue's budget of one minute and as a
real-time factor (seconds of compute per second of speech generated). BLAS threads are pinned to
one before numpy loads.

    .venv/bin/python benchmarks/corpus_speed.py
"""

from __future__ import annotations

import os

for var in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ[var] = "1"

import tempfile  # noqa: E402  (after the thread pinning, which must precede numpy)
import time  # noqa: E402
from pathlib import Path  # noqa: E402

from crossmap.characters import load_character  # noqa: E402
from dam.actor.takes import generate_takes, write_corpus  # noqa: E402
from dam.phones.lexicon import Lexicon  # noqa: E402

BUDGET_S = 60.0


def main() -> None:
    if hasattr(os, "sched_setaffinity"):
        os.sched_setaffinity(0, {sorted(os.sched_getaffinity(0))[0]})
    t0 = time.perf_counter()
    character, actor = load_character("tilly"), load_character("actor")
    Lexicon().pronounce("warm")  # load CMUdict once, outside both timings
    t_setup = time.perf_counter() - t0

    t0 = time.perf_counter()
    takes = list(generate_takes(100, 0, character, actor))
    t_render = time.perf_counter() - t0
    speech = sum(t.alignment.end for t, _ in takes)

    with tempfile.TemporaryDirectory() as tmp:
        t0 = time.perf_counter()
        write_corpus(Path(tmp) / "corpus", character=character, actor=actor,
                     character_name="tilly", actor_name="actor")
        t_write = time.perf_counter() - t0

    print(f"setup (rigs + CMUdict): {t_setup:6.2f} s")
    print(f"render 100 takes in memory: {t_render:6.2f} s  ({speech / 60:.1f} min of speech, "
          f"real-time factor {t_render / speech:.4f})")
    print(f"write_corpus (all files):   {t_write:6.2f} s  ratio to the {BUDGET_S:.0f} s budget: "
          f"{t_write / BUDGET_S:.2f}")


if __name__ == "__main__":
    main()
