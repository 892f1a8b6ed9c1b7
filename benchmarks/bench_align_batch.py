"""``dam align-batch`` scaling: the same recordings with ``--jobs 2`` against ``--jobs 1``.

Sixty recordings: the five LibriVox recordings of ../shared/external/speech/pocketsphinx with
their transcripts (when present) and copies of the committed fixture, aligned end to end through
the command line (start-up, dask cluster and all), alternately, best of ``--repeat``.

    .venv/bin/python benchmarks/bench_align_batch.py [--append]
"""

from __future__ import annotations

import argparse
import datetime
import os
import shutil
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
SHARED = Path(os.environ.get("CROSSMAP_SHARED") or ROOT.parent / "shared") / "external" / "speech" / "pocketsphinx"
FIXTURE = ROOT / "dam" / "data" / "speech"
N = 60


def recordings(folder: Path) -> None:
    shared = sorted(SHARED.glob("*.wav")) if SHARED.is_dir() else []
    for wav in shared:
        shutil.copy(wav, folder / wav.name)
        shutil.copy(wav.with_suffix(".txt"), folder / f"{wav.stem}.txt")
    for i in range(N - len(shared)):
        shutil.copy(FIXTURE / "dashwood.wav", folder / f"fixture{i}.wav")
        shutil.copy(FIXTURE / "dashwood.txt", folder / f"fixture{i}.txt")


def run(folder: Path, out: Path, jobs: int) -> float:
    shutil.rmtree(out, ignore_errors=True)
    t = time.perf_counter()
    subprocess.run([sys.executable, "-m", "dam.cli", "align-batch", str(folder), "--out", str(out),
                    "--jobs", str(jobs), "--quiet"], check=True, capture_output=True)
    return time.perf_counter() - t


def main() -> None:
    parser = argparse.ArgumentParser()
    parser.add_argument("--repeat", type=int, default=3)
    parser.add_argument("--append", action="store_true")
    args = parser.parse_args()
    with tempfile.TemporaryDirectory() as tmp:
        folder = Path(tmp) / "rec"
        folder.mkdir()
        recordings(folder)
        times = {1: [], 2: []}
        for _ in range(args.repeat):
            for jobs in (1, 2):
                times[jobs].append(run(folder, Path(tmp) / f"out{jobs}", jobs))
    one, two = min(times[1]), min(times[2])
    load = os.getloadavg()[0]
    line = (f"{N} recordings: --jobs 1 {one:.2f} s, --jobs 2 {two:.2f} s, speed-up {one / two:.2f}x "
            f"(best of {args.repeat}; load average {load:.1f} on {os.cpu_count()} cores)")
    print(line)
    if args.append:
        with open(ROOT / "benchmarks" / "RESULTS.md", "a", encoding="utf-8") as f:
            f.write(f"\n## `dam align-batch` scaling — `benchmarks/bench_align_batch.py` ({datetime.date.today()})\n\n"
                    f"{line}.\n")


if __name__ == "__main__":
    main()
