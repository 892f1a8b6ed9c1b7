"""Speed and accuracy of ``dam.speech.aligner`` on one core, against pocketsphinx's own two-pass alignment.

Measured in one run:

1. Real-time factor (compute seconds per second of audio) of ``dam align`` on 30 s or more of speech
   *including start-up*: a fresh Python process that imports dam, loads the model, reads, resamples,
   normalizes and aligns, timed from process start. The speech is the shared pocketsphinx
   recordings plus the committed fixture, concatenated with 0.5 s pauses (or, without the shared
   folder, the fixture repeated). Baseline in the same way: a fresh process running the bare
   pocketsphinx Decoder API on the same 16 kHz samples (what ``pocketsphinx align -phone_align yes``
   does), so the ratio is our overhead.
2. Per-file agreement with pocketsphinx's reference phone alignments (same phone sequence, median
   and maximum absolute boundary difference), and the fixture against its synthesizer's segments.
3. No-transcript mode: recognition real-time factor and the phone error rate against the references.
4. The offline G2P fallback (gruut's English CRF model) on 1000 random dictionary words, seed 0.

    .venv/bin/python benchmarks/bench_aligner.py
"""

from __future__ import annotations

import json
import os
import random
import re
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np
import soundfile as sf

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))
sys.path.insert(0, str(ROOT / "tests"))

from conftest import SHARED  # noqa: E402
from dam.speech.aligner import Aligner  # noqa: E402
from dam.phones.lexicon import g2p_available
from dam.evaluate.metrics import phone_errors  # noqa: E402

REF = SHARED / "external" / "speech" / "pocketsphinx"
FIXTURE = ROOT / "dam" / "data" / "speech" / "dashwood"

TIMED_OURS = """
import sys, time; t0 = time.perf_counter()
from dam.speech.aligner import align
a = align(sys.argv[1], open(sys.argv[2]).read())
print(time.perf_counter() - t0)
"""
TIMED_BASELINE = """
import sys, time; t0 = time.perf_counter()
import soundfile, pocketsphinx
x, rate = soundfile.read(sys.argv[1], dtype="int16")
d = pocketsphinx.Decoder(lm=None, bestpath=False, loglevel="FATAL")
d.set_align_text(open(sys.argv[2]).read())
for _ in range(2):
    d.start_utt(); d.process_raw(x.tobytes(), full_utt=True); d.end_utt()
    if _ == 0: d.set_alignment()
assert sum(1 for _ in d.get_alignment().phones()) > 0
print(time.perf_counter() - t0)
"""


def reference(utt: str):
    ref = json.loads((REF / f"{utt}.phone.json").read_text())
    phones = []
    for p in (p for w in ref["w"] for p in w["w"]):
        if not (phones and p["t"] == "SIL" == phones[-1][1]):
            phones.append((p["b"], p["t"]))
    return np.array([b for b, _ in phones]), [t for _, t in phones]


def pinned_process(code: str, *args) -> tuple[float, float]:
    """(seconds reported by the child from its start, wall seconds including interpreter start)."""
    t0 = time.perf_counter()
    cpu = sorted(os.sched_getaffinity(0))[0]
    out = subprocess.run(["taskset", "-c", str(cpu), sys.executable, "-c", code, *args], capture_output=True,
                         text=True, check=True, cwd=ROOT).stdout.split()
    return float(out[0]), time.perf_counter() - t0


def long_speech(tmp: Path) -> tuple[Path, Path, float, str]:
    """>= 30 s of speech with its normalized transcript, written as a 16 kHz WAV."""
    pause = np.zeros(8000)
    if REF.is_dir():
        utts = sorted(p.stem.removesuffix(".phone") for p in REF.glob("*.phone.json"))
        parts = [(sf.read(REF / f"{u}.wav")[0], (REF / f"{u}.txt").read_text().strip()) for u in utts]
        parts.append((np.fromfile(REF / "goforward.raw", dtype="<i2") / 32768.0, "go forward ten meters"))
        source = f"{len(utts)} LibriVox recordings + goforward.raw + the fixture"
    else:
        parts, source = [], "the fixture repeated"
    fixture = (sf.read(f"{FIXTURE}.wav")[0],
               "mister dashwood paid ten dollars in nineteen ninety nine and then he went home")
    parts.append(fixture)
    while sum(len(x) for x, _ in parts) + 8000 * len(parts) < 30 * 16000:
        parts.append(fixture)
    x = np.concatenate([np.concatenate([x, pause]) for x, _ in parts])
    wav, txt = tmp / "long.wav", tmp / "long.txt"
    sf.write(wav, x, 16000, subtype="PCM_16")
    txt.write_text(" ".join(t for _, t in parts))
    return wav, txt, len(x) / 16000, source


def main() -> None:
    os.sched_setaffinity(0, {sorted(os.sched_getaffinity(0))[0]})
    print(f"# dam.speech.aligner benchmark ({time.strftime('%Y-%m-%d')}), one core\n")

    with tempfile.TemporaryDirectory() as tmp:
        wav, txt, duration, source = long_speech(Path(tmp))
        print(f"## 1. Real-time factor including start-up ({duration:.1f} s of speech: {source})\n")
        print("| aligner | in-process time | wall time incl. interpreter start | RTF (wall) |")
        print("|---|---|---|---|")
        programs = {"dam.speech.aligner.align": TIMED_OURS, "bare pocketsphinx Decoder": TIMED_BASELINE}
        runs = {name: [] for name in programs}
        for _ in range(5):  # interleaved, so that load from other processes hits both alike
            for name, code in programs.items():
                runs[name].append(pinned_process(code, str(wav), str(txt)))
        rows = {}
        for name, times in runs.items():
            inner, wall = min(r[0] for r in times), min(r[1] for r in times)
            rows[name] = wall
            print(f"| {name} | {inner:.2f} s | {wall:.2f} s | {wall / duration:.3f} |")
        print(f"\nRatio ours / baseline (wall, best of 5 interleaved): "
              f"{rows['dam.speech.aligner.align'] / rows['bare pocketsphinx Decoder']:.2f}\n")

    aligner = Aligner()
    if REF.is_dir():
        print("## 2. Agreement with pocketsphinx's reference phone alignments\n")
        print("| recording | s | phones | same sequence | median abs boundary diff | max |")
        print("|---|---|---|---|---|---|")
        utts = sorted(p.stem.removesuffix(".phone") for p in REF.glob("*.phone.json"))
        for u in utts:
            a = aligner.align(REF / f"{u}.wav", (REF / f"{u}.txt").read_text())
            starts, labels = reference(u)
            same = a.labels == labels
            d = np.abs(a.starts - starts) if same else np.array([np.nan])
            print(f"| {u[-4:]} | {a.end:.2f} | {len(a)} | {same} | {1000 * np.median(d):.1f} ms | "
                  f"{1000 * d.max():.1f} ms |")
    rows = [line.split("\t") for line in Path(f"{FIXTURE}.phones.tsv").read_text().splitlines()]
    a = aligner.align(f"{FIXTURE}.wav", Path(f"{FIXTURE}.txt").read_text())
    gt = np.array([float(r[0]) for r in rows])
    same = a.labels == [r[2] for r in rows]
    d = np.abs(a.starts - gt) if same else np.array([np.nan])
    print(f"\nFixture vs Festival's own segments: same sequence {same}, median {1000 * np.median(d):.1f} ms, "
          f"90th percentile {1000 * np.percentile(d, 90):.1f} ms, max {1000 * d.max():.1f} ms\n")

    if REF.is_dir():
        print("## 3. No transcript: recognized with the en-us LM, then aligned\n")
        print("| recording | phone error rate | recognized |")
        print("|---|---|---|")
        aligner.align(f"{FIXTURE}.wav")  # load the language model outside the timing
        errors = total = 0
        t0, audio = time.perf_counter(), 0.0
        for u in utts:
            a = aligner.align(REF / f"{u}.wav")
            audio += a.end
            ref = [p for p in reference(u)[1] if p != "SIL"]
            e = phone_errors([p for p in a.labels if p != "SIL"], ref)
            errors, total = errors + e, total + len(ref)
            print(f"| {u[-4:]} | {e / len(ref):.3f} | {' '.join(a.info.words)} |")
        rtf = (time.perf_counter() - t0) / audio
        print(f"\nPhone error rate (edit distance / reference phones, SIL excluded): **{errors / total:.3f}** "
              f"({errors}/{total}); recognition + alignment RTF {rtf:.3f} (model loaded)\n")

    print("## 4. G2P fallback (gruut CRF) on 1000 random pocketsphinx dictionary words, seed 0\n")
    if not g2p_available():
        print("gruut not installed (pip install 'crossmap-dam[g2p]')")
        return
    from pocketsphinx import get_model_path

    from dam.phones.lexicon import g2p as _g2p

    prons: dict[str, list[list[str]]] = {}
    for line in Path(get_model_path("en-us/cmudict-en-us.dict")).read_text().splitlines():
        w, *ph = line.split()
        prons.setdefault(re.sub(r"\(\d+\)$", "", w), []).append(ph)
    words = random.Random(0).sample(sorted(w for w in prons if re.fullmatch(r"[a-z']+", w)), 1000)
    t0 = time.perf_counter()
    guesses = {w: _g2p(w) for w in words}
    ms = 1000 * (time.perf_counter() - t0) / len(words)
    errs = tot = exact = 0
    for w, g in guesses.items():
        best = min(prons[w], key=lambda r: phone_errors(g or [], r))
        e = phone_errors(g or [], best)
        errs, tot, exact = errs + e, tot + len(best), exact + (e == 0)
    print(f"phone error rate {errs / tot:.3f}, words exactly right {exact / len(words):.3f}, "
          f"{ms:.2f} ms/word (the model may have seen these words in training: an optimistic bound)")


if __name__ == "__main__":
    main()
