"""Live lip-sync (``dam.live``): latency, real-time factor on one core, and what streaming costs.

Measured in one run, on one CPU (the process pins itself to CPU 0, one BLAS thread):

1. Virtual actor, no recognition: each test take's TextGrid streamed phone by phone
   (``stream_alignment``, 10 ms steps; ``reveal`` 0 and 30 ms, a perfect and a delayed recognizer;
   without and with the transcript's next phones told ahead, ``upcoming``) at several lookaheads, scored against the truth (NRMSE on speech frames, :func:`dam.evaluate.metrics.score`)
   beside offline synthesis of the same TextGrid; the ratio streaming / offline is the cost. Two
   DAMs trained on the corpus's train takes: the selected one (``dam.CV_SELECTED``) and
   the DAM's defaults (which choose their complexity from the takes), at the corpus's 60 fps and,
   from the same models, at 25 fps.
2. Recorded speech with transcripts (the shared pocketsphinx recordings and the committed
   fixture): streamed in 20 ms chunks as fast as it goes, for every lookahead: the audio-time
   latency from each speech phone's end to its last frame's emission (p50, p95, max), and the
   curves against offline ``dam synth --audio`` (forced alignment, then synthesis): correlation
   per lip control on speech frames, NRMSE between the two, and the phone error rate of the
   streamed phones against the forced alignment's.
3. The same recordings fed in real time (``realtime=True``, as a microphone) at the default
   lookahead: wall-clock latency and the real-time factor (CPU seconds of recognition, synthesis
   and a CSV recorder per second of audio), and the same without a transcript (phone loop).

    .venv/bin/python benchmarks/bench_live.py --corpus out/corpus [--work DIR]

The corpus is made (``dam corpus``, 100 takes, seed 0) when the folder does not exist; the models
are trained into ``--work`` (default: beside the corpus) when missing there.
"""

from __future__ import annotations

import argparse
import json
import os
import sys
import time
import warnings
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))
sys.path.insert(0, str(ROOT / "tests"))

from fixtures import SHARED  # noqa: E402

REF = SHARED / "external" / "speech" / "pocketsphinx"
FIXTURE = ROOT / "dam" / "data" / "speech" / "dashwood"
LOOKAHEADS = (0.0, 0.05, 0.1, 0.15, 0.2, 0.3)
LIPS = ("jawOpen", "mouthClose", "mouthPucker", "mouthFunnel")


def recordings():
    stems = sorted(p.with_suffix("") for p in REF.glob("*.wav")) if REF.is_dir() else []
    return [(s.with_suffix(".wav"), s.with_suffix(".txt").read_text()) for s in stems + [FIXTURE]]


def models(corpus: Path, work: Path):
    from dam.corpus import read_corpus
    from dam.model.dam import CV_SELECTED, DAM
    from dam.model.file import load_model, save_model

    out = {}
    for name, params in (("selected", CV_SELECTED), ("defaults", {})):
        path = work / f"live-{name}.dam.npz"
        if not path.is_file():
            alignments, curves = zip(*read_corpus(corpus).pairs("train"))
            t = time.perf_counter()
            save_model(DAM(**params).fit(list(alignments), list(curves)), path)
            print(f"# trained {name} DAM in {time.perf_counter() - t:.0f} s -> {path}", flush=True)
        out[name] = load_model(path)
    return out


def virtual_actor(corpus: Path, dams) -> dict:
    from dam.corpus import read_corpus
    from dam.evaluate.metrics import score
    from dam.live.outputs import CurvesRecorder
    from dam.live.phones import UPCOMING
    from dam.live.session import stream_alignment
    from dam.synthesis.synth import synthesize

    pairs = read_corpus(corpus).pairs("test")
    result = {}
    for name, est in dams.items():
        m = est.model_
        for fps in (60.0, 25.0):
            alignments = [a for a, _ in pairs]
            off = [synthesize(m, a, fps) for a in alignments]
            truths = [_frames(c if fps == c.fps else c.resample(fps), o.n_frames) for (_, c), o in zip(pairs, off)]
            off = [_frames(o, t.n_frames) for o, t in zip(off, truths)]
            offline = score(truths, off, alignments).mean()["nrmse"]
            row = {"offline": offline}
            for reveal, upcoming in ((0.0, 0), (0.03, 0), (0.0, UPCOMING), (0.03, UPCOMING)):
                for L in LOOKAHEADS:
                    outs = []
                    for a in alignments:
                        rec = CurvesRecorder(m.controls, fps)
                        stream_alignment(m, a, lookahead=L, reveal=reveal, upcoming=upcoming, fps=fps, outputs=[rec])
                        outs.append(rec.curves())
                    s = score(truths, [_frames(o, t.n_frames) for o, t in zip(outs, truths)],
                              alignments).mean()["nrmse"]
                    row[f"reveal={reveal * 1000:g}ms L={L * 1000:g}ms" + (f" ahead={upcoming}" if upcoming else "")] = s
            result[f"{name} {fps:g}fps"] = row
            print(f"{name} DAM {fps:g} fps, {len(pairs)} test takes: offline NRMSE {offline:.4f}", flush=True)
            for key, v in row.items():
                if key != "offline":
                    print(f"  streamed {key}: NRMSE {v:.4f}  ratio {v / offline:.3f}", flush=True)
    return result


def _frames(curves, n: int):
    """The first ``n`` frames (a resampled truth may have one frame fewer than the synthesis)."""
    from crossmap.core.curves import Curves

    n = min(n, curves.n_frames)
    return Curves(curves.values[:n], curves.controls, curves.fps, curves.start)


def offline_audio(est, recs):
    from dam.speech.aligner import Aligner
    from dam.synthesis.synth import synthesize

    aligner, out = Aligner(), []
    for wav, text in recs:
        a = aligner.align(wav, text)
        out.append((a, synthesize(est.model_, a)))
    return out


def compare(stream, offline_curves, offline_alignment, stream_phones):
    """Lip-control frames of both curve sets on the offline alignment's speech frames, and the phone
    error rate of the streamed phones against it."""
    from dam.evaluate.metrics import phone_errors, speech_frames

    n = min(stream.n_frames, offline_curves.n_frames)
    speech = speech_frames(np.arange(n) / stream.fps, offline_alignment)
    cols = [list(stream.controls).index(c) for c in LIPS]
    ref = offline_alignment.labels
    return (stream.values[:n][speech][:, cols], offline_curves.select(stream.controls).values[:n][speech][:, cols],
            phone_errors(stream_phones.labels, ref) / len(ref))


def lip_scores(S, O) -> tuple[dict, float]:
    """Correlation per lip control and the NRMSE of ``S`` against ``O`` (n_frames, n_lips)."""
    corr = {c: float(np.corrcoef(S[:, k], O[:, k])[0, 1]) for k, c in enumerate(LIPS)}
    return corr, float(np.mean(np.sqrt(((S - O) ** 2).mean(axis=0)) / O.std(axis=0)))


def speech(dams, recs, realtime_only=False) -> dict:
    from dam.live.outputs import CurvesRecorder
    from dam.live.phones import UPCOMING, RecognizedPhones
    from dam.live.session import file_chunks, stream_audio
    from dam.live.synth import DEFAULT_LOOKAHEAD
    from dam.synthesis.synth import synthesize

    result = {}
    for name, est in dams.items():
        offline = offline_audio(est, recs)
        m = est.model_
        sweep = [] if realtime_only else list(LOOKAHEADS)
        runs = [(L, False, True, UPCOMING) for L in sweep] + [(DEFAULT_LOOKAHEAD, True, True, UPCOMING),
                                                              (DEFAULT_LOOKAHEAD, True, False, UPCOMING)]
        if sweep:       # what the transcript's next phones buy
            runs.append((DEFAULT_LOOKAHEAD, False, True, 0))
        for L, realtime, transcript, upcoming in runs:
            lat, per, cpu, dur, S, O, each, R, RO = [], [], 0.0, 0.0, [], [], [], [], []
            for (wav, text), (a_off, c_off) in zip(recs, offline):
                rec = CurvesRecorder(m.controls, m.fps)
                recognizer = RecognizedPhones(text if transcript else None, upcoming=upcoming)
                with warnings.catch_warnings():
                    warnings.simplefilter("ignore")
                    report = stream_audio(est, file_chunks(wav), recognizer=recognizer, lookahead=L, outputs=[rec],
                                          realtime=realtime)
                lat.append(report.latencies())
                cpu, dur = cpu + report.cpu_seconds, dur + report.duration
                s_, o_, pe = compare(rec.curves(), c_off, a_off, report.phones)
                S.append(s_)
                O.append(o_)
                each.append(lip_scores(s_, o_)[0])
                per.append(pe)
                if sweep and L == sweep[0] and not realtime:
                    # the recognition's share: the streamed phones synthesized offline (no lookahead)
                    s_, o_, _ = compare(synthesize(m, report.phones), c_off, a_off, report.phones)
                    R.append(s_)
                    RO.append(o_)
            if R and len(R) == len(recs):
                corr, nrmse = lip_scores(np.vstack(R), np.vstack(RO))
                result[f"{name} streamed phones synthesized offline"] = {"corr": corr, "nrmse_vs_offline": nrmse}
                print(f"{name} streamed phones synthesized offline (no lookahead): correlation with offline "
                      + ", ".join(f"{c} {v:.3f}" for c, v in corr.items()) + f"; lip NRMSE vs offline {nrmse:.3f}",
                      flush=True)
            lat = np.concatenate(lat) * 1000
            corr, nrmse = lip_scores(np.vstack(S), np.vstack(O))
            key = (f"{name} L={L * 1000:g}ms {'realtime' if realtime else 'fast'} "
                   f"{'transcript' if transcript else 'no transcript'}{'' if upcoming else ', no phones ahead'}")
            row = {"latency_ms": {"p50": float(np.percentile(lat, 50)), "p95": float(np.percentile(lat, 95)),
                                  "max": float(lat.max()), "clock": "wall" if realtime else "audio"},
                   "rtf": cpu / dur, "corr": corr, "corr_min_recording": {c: min(e[c] for e in each) for c in LIPS},
                   "nrmse_vs_offline": nrmse, "per": float(np.mean(per)), "audio_s": dur}
            result[key] = row
            print(f"{key}: latency ({row['latency_ms']['clock']}) p50 {row['latency_ms']['p50']:.0f} p95 "
                  f"{row['latency_ms']['p95']:.0f} max {row['latency_ms']['max']:.0f} ms; RTF {row['rtf']:.3f}; "
                  "correlation with offline (all speech frames; worst recording) "
                  + ", ".join(f"{c} {v:.3f} ({row['corr_min_recording'][c]:.3f})" for c, v in corr.items())
                  + f"; lip NRMSE vs offline {nrmse:.3f}; PER {row['per']:.3f}", flush=True)
    return result


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--corpus", default=str(ROOT / "out" / "corpus"))
    ap.add_argument("--work", help="folder for the trained models (default: the corpus's parent)")
    ap.add_argument("--json", help="write all numbers to this file")
    ap.add_argument("--part", choices=("all", "virtual-actor", "speech"), default="all", help="what to measure")
    args = ap.parse_args()
    os.sched_setaffinity(0, {sorted(os.sched_getaffinity(0))[0]})
    from threadpoolctl import threadpool_limits

    threadpool_limits(1)
    corpus = Path(args.corpus)
    if not corpus.is_dir():
        from dam.actor.takes import write_corpus

        write_corpus(corpus, n_takes=100, seed=0, progress=False)
    work = Path(args.work) if args.work else corpus.parent
    print(f"# {time.strftime('%Y-%m-%d %H:%M')}, load average {os.getloadavg()[0]:.2f}, one CPU", flush=True)
    dams = models(corpus, work)
    recs = recordings()
    print(f"# {len(recs)} recordings, {sum(len(t.split()) for _, t in recs)} words", flush=True)
    out = {}
    if args.part in ("all", "virtual-actor"):
        out["virtual_actor"] = virtual_actor(corpus, dams)
    if args.part in ("all", "speech"):
        out["speech"] = speech(dams, recs)
    print(f"# done, load average {os.getloadavg()[0]:.2f}", flush=True)
    if args.json:
        Path(args.json).write_text(json.dumps(out, indent=1))


if __name__ == "__main__":
    main()
