"""Phone-boundary error of ``dam.speech.aligner`` (pocketsphinx) against known boundaries: the measurement
behind ``dam corpus --aligner-error`` and ``--short-pauses`` (dam/actor/channel.py).

Real speech with hand-labelled phone boundaries cannot be redistributed, so the known boundaries
come from a synthesizer: Festival's HTS voice (cmu_us_slt_arctic_hts) speaks the virtual actor's
sentences and saves its own phone segments, as ``tests/data/speech/make_dashwood.sh`` does for the
aligner's fixture. ``dam.speech.aligner`` then aligns each recording with its text, and every interior
boundary between phones the two agree on is compared. Synthetic speech is the easy case for an
aligner (clean, no reverberation, the synthesizer's own timing model), so the numbers are a lower
bound on what it does to real recordings.

Printed in one run: the boundary error distribution (mean absolute, median, 90th/99th percentile,
bias), the Laplace scale that matches its mean absolute error, and the pauses the aligner
splits out between words where the synthesizer made none (how often, how long).

Needs ``apt-get install festival festvox-us-slt-hts sox``::

    .venv/bin/python benchmarks/aligner_error.py --sentences 40
"""

from __future__ import annotations

import argparse
import difflib
import shutil
import subprocess
import sys
import tempfile
from pathlib import Path

import numpy as np

# Festival's radio phone set -> ARPAbet (flaps and syllabic consonants as CMUdict spells them)
FESTIVAL = {"pau": "SIL", "h#": "SIL", "ax": "AH", "axr": "ER", "dx": "T", "ix": "IH", "el": "L", "em": "M",
            "en": "N", "nx": "N"}


def synthesize(sentences, folder: Path) -> list[tuple[Path, list]]:
    """16 kHz WAVs and the synthesizer's phone segments ``[(start, end, label)]`` of each sentence."""
    script = ["(voice_cmu_us_slt_arctic_hts)"]
    for i, text in enumerate(sentences):
        quoted = text.replace("\\", " ").replace('"', " ")
        script += [f'(set! utt (Utterance Text "{quoted}"))', "(utt.synth utt)",
                   f'(utt.save.wave utt "{folder}/raw{i}.wav" \'riff)', f'(utt.save.segs utt "{folder}/s{i}.segs")']
    (folder / "synth.scm").write_text("\n".join(script) + "\n")
    subprocess.run(["festival", "-b", str(folder / "synth.scm")], check=True)
    out = []
    for i in range(len(sentences)):
        wav = folder / f"s{i}.wav"
        subprocess.run(["sox", str(folder / f"raw{i}.wav"), "-r", "16000", "-c", "1", "-b", "16", str(wav)], check=True)
        segs, t, body = [], 0.0, False
        for line in (folder / f"s{i}.segs").read_text().splitlines():
            if line.startswith("#"):
                body = True
                continue
            if body and line.split():
                end, _, lab = line.split()[:3]
                segs.append((t, float(end), FESTIVAL.get(lab, lab.upper())))
                t = float(end)
        out.append((wav, segs))
    return out


def compare(truth: list, found) -> tuple[list[float], list[float]]:
    """Signed errors (s) of the interior boundaries both agree on, and the durations of the pauses
    ``found`` splits out between two phones that the truth has adjacent."""
    t_speech = [(s, lab) for s, _, lab in truth if lab != "SIL"]
    f_speech = [(p.start, p.label) for p in found.phones if p.label != "SIL"]
    matcher = difflib.SequenceMatcher(a=[lab for _, lab in t_speech], b=[lab for _, lab in f_speech], autojunk=False)
    errors = []
    for a, b, n in matcher.get_matching_blocks():
        errors += [f_speech[b + k][0] - t_speech[a + k][0] for k in range(1, n)]
    true_sil = [(s, e) for s, e, lab in truth if lab == "SIL"]
    pauses = [p.duration for p in found.phones[1:-1] if p.label == "SIL"
              and not any(s < p.end and e > p.start for s, e in true_sil)]
    return errors, pauses


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--sentences", type=int, default=40, help="virtual-actor sentences to synthesize (default 40)")
    args = p.parse_args(argv)
    missing = [tool for tool in ("festival", "sox") if shutil.which(tool) is None]
    if missing:
        print(f"needs {', '.join(missing)}: apt-get install festival festvox-us-slt-hts sox", file=sys.stderr)
        return 2
    from dam.actor.sentences import load_sentences, split_phrases
    from dam.speech.aligner import Aligner

    sentences = load_sentences()[:args.sentences]
    aligner = Aligner()
    errors, pauses, boundaries = [], [], 0
    with tempfile.TemporaryDirectory() as tmp:
        for (wav, truth), text in zip(synthesize(sentences, Path(tmp)), sentences):
            e, q = compare(truth, aligner.align(wav, text))
            errors += e
            pauses += q
            boundaries += sum(len(words) - 1 for words in split_phrases(text))
    e = np.abs(np.array(errors)) * 1000
    print(f"{len(sentences)} sentences (Festival HTS, cmu_us_slt_arctic_hts), {len(e)} interior boundaries "
          f"compared:")
    print(f"  |error| mean {e.mean():.1f} ms, median {np.median(e):.1f}, 90th percentile "
          f"{np.percentile(e, 90):.1f}, 99th {np.percentile(e, 99):.1f}, max {e.max():.1f}; bias "
          f"{1000 * np.mean(errors):+.1f} ms; within 20 ms {np.mean(e <= 20):.1%}")
    print(f"  a Laplace of the same mean absolute error: scale {e.mean():.1f} ms (its median would be "
          f"{e.mean() * np.log(2):.1f}, its 90th percentile {e.mean() * np.log(10):.1f})")
    print(f"  pauses split out where the synthesizer had none: {len(pauses)} at {boundaries} word boundaries "
          f"inside phrases ({len(pauses) / max(boundaries, 1):.1%}); durations "
          f"{', '.join(f'{1000 * d:.0f}' for d in sorted(pauses)) or '-'} ms")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
