"""Few short clips of video-tracked lip motion: the issue's real-data protocol, on the virtual actor.

Issue 15 measured every method on real recordings that are not in this repository: lip aperture and
mouth width tracked from video of 11 short sentences at 25 fps, z-scored per clip, phones from a
forced aligner, leave one clip out (about 30 s of training speech per fold), z-RMSE on the speech
frames (1.0 = predicting the clip's mean). This script runs that protocol on the virtual actor, so
the result can be reproduced and the same failure looked for:

- **Video**: each take's actor face is filmed as in ``benchmarks/trackers.py`` (section 1:
  :func:`dam.actor.landmarks.film`, head motion, white and drifting pixel jitter, lost frames),
  written as a MediaPipe landmark file and read back with crossmap's reader; the two measures are
  :func:`crossmap.markers.trackers.mouth_measures` (lip opening, mouth width), lost frames
  interpolated as a tracker's export would be.
- **Clips**: each sentence cut at the word end nearest ``--cut`` seconds (real clips are short
  sentences, the actor's last about 6 s), z-scored per clip.
- **Phones**: the true alignment through the measurement channel's aligner
  (:func:`dam.actor.channel.align`: boundary error, split short pauses, audio-visual offset).
- **Score**: each method trained on the other clips, z-RMSE on the held-out clip's speech frames
  (:func:`dam.evaluate.metrics.speech_frames`) against its measured (tracked) features, the only
  reference real data has; averaged over clips, then over sessions (seeds). Each method's mean
  against the default DAM's comes with its 95% interval over resamples of the clips, each session's
  clips drawn from its own, every method on the same draws (a paired bootstrap): how sure the
  verdict of 12 clips a session is, not how another speaker would come out.

Two conditions: ``realistic`` (the default jitter, ``dam corpus --channel``'s aligner: 25 ms, 20 ms
offsets) and ``harsh`` (jitter doubled, 40 ms boundary error, 40 ms offsets). The rows are the
methods with their defaults, and the DAM with DESIGN.md's starting numbers (degree 3, up to 3 modes,
exponent 2, U = 1, no shrinkage, no priors, the paper's local time): the model the issue measured on
the real recordings.

    .venv/bin/python benchmarks/dam_video_clips.py                       # 3 sessions x 2 conditions, 2 processes
    .venv/bin/python benchmarks/dam_video_clips.py --seeds 7 --conditions realistic --methods dam phone-mean
    .venv/bin/python benchmarks/dam_video_clips.py --report benchmarks/dam_video_clips.json   # its tables again
"""

from __future__ import annotations

import argparse
import json
import os
import sys
import tempfile
import time
import warnings
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path

os.environ.setdefault("OMP_NUM_THREADS", "1")

import numpy as np  # noqa: E402

HERE = Path(__file__).resolve().parent
METHODS = {"phone-mean": "phone_mean", "dam": "dam", "mmm": "mmm", "cohen-massaro": "cohen_massaro"}
#: DESIGN.md section 4's numbers, without what issue 15 added: the DAM the issue measured.
DESIGN_DAM = {"degree": 3, "max_modes": 3, "exponent": 2.0, "clamp": 1.0, "shrink_level": 0.0, "shrink_shape": 0.0,
              "sigma_prior": 0.0, "magnitude": False, "timebase": 0.0, "closure": False, "short_pause": 0.0,
              "cutoff": 1e-6}
FEATURES = ("lip opening", "mouth width")


def conditions():
    from dam.actor.channel import REALISTIC, Channel
    from dam.actor.landmarks import Jitter

    return {"realistic": (Jitter(), REALISTIC),
            "harsh": (Jitter(white_px=0.8, drift_px=0.8),
                      Channel(aligner_error=40.0, short_pauses=REALISTIC.short_pauses, av_offset=40.0))}


def parse_args(argv=None):
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--seeds", type=int, nargs="+", default=[7, 8, 9], help="one session of clips per seed")
    p.add_argument("--clips", type=int, default=12, help="clips per session (default 12: 11 to train on)")
    p.add_argument("--cut", type=float, default=3.0, help="clip length to aim at, s (default 3)")
    p.add_argument("--conditions", nargs="+", choices=("realistic", "harsh"), default=["realistic", "harsh"])
    p.add_argument("--methods", nargs="+", choices=list(METHODS), default=list(METHODS))
    p.add_argument("--no-design-dam", action="store_true", help="leave out the row of DESIGN.md's DAM")
    p.add_argument("--dam-params", action="append", default=[], metavar="JSON",
                   help="a further DAM configuration (a row of its own); repeatable")
    p.add_argument("--jobs", type=int, default=2, help="processes, one session and condition each")
    p.add_argument("--out", type=Path, default=HERE / "dam_video_clips.json")
    p.add_argument("--report", type=Path, metavar="JSON", help="print the tables of a run's JSON, run nothing")
    return p.parse_args(argv)


def _truncated(alignment, t1: float, shortest: float = 0.03):
    """The phones of ``alignment`` before ``t1``, the last one ending there (one shorter than
    ``shortest`` joins the phone before it)."""
    from dam.phones.alignment import Alignment

    phones = [[p.start, min(p.end, t1), p.label] for p in alignment.phones if p.start < t1 - shortest]
    phones[-1][1] = t1
    return Alignment(phones)


def session_clips(seed: int, n_clips: int, cut: float, jitter, channel, folder: Path):
    """(aligned phones, z-scored Curves of the two features) of each clip of one session."""
    import crossmap
    from crossmap.characters import load_character
    from crossmap.core.curves import Curves
    from crossmap.io.mediapipe import write_landmarks_npz
    from crossmap.markers.trackers import mouth_measures
    from dam.actor.channel import align
    from dam.actor.landmarks import Camera, film, landmark_points, to_mediapipe
    from dam.actor.takes import generate_takes

    tilly, actor = load_character("tilly"), load_character("actor")
    camera = Camera()
    out = []
    for i, (take, _) in enumerate(generate_takes(n_clips, seed, tilly, actor, fps=25.0)):
        rng = np.random.default_rng([seed, 15, i])
        uvz, centre = film(landmark_points(actor, "actor", take.actor.values), 25.0, rng, camera=camera, jitter=jitter)
        path = folder / f"s{seed}-{i}.npz"
        with open(path, "wb") as f:
            write_landmarks_npz(f, to_mediapipe(uvz, centre, camera), 25.0, camera.size)
        X = np.column_stack(mouth_measures(crossmap.load(path)))
        t = np.arange(len(X)) / 25.0
        for k in range(X.shape[1]):                     # lost frames: interpolated, as an export fills them
            ok = np.isfinite(X[:, k])
            X[:, k] = np.interp(t, t[ok], X[ok, k])
        ends = np.array([w.end for w in take.alignment.words])
        n = int(round(ends[np.argmin(np.abs(ends - cut))] * 25.0))
        # the phones end at frame n's time and the curves a frame before, as an aligner ends at the
        # audio's end and a video at its last frame (scoring samples on the curves' frames)
        Z = X[:n]
        Z = (Z - Z.mean(axis=0)) / Z.std(axis=0)
        aligned, _ = align(take.alignment, channel, rng)
        out.append((_truncated(aligned, n / 25.0), Curves(Z, ["lipOpening", "mouthWidth"], 25.0)))
    return out


def estimators(args) -> dict:
    from dam.evaluate.compare import METHODS as CLASSES

    rows = {m: (METHODS[m], {}) for m in args.methods}
    if not args.no_design_dam:
        rows["DAM, DESIGN.md's numbers"] = ("dam", DESIGN_DAM)
    for text in args.dam_params:
        rows[f"DAM {text}"] = ("dam", json.loads(text))
    return {label: (CLASSES[key], params) for label, (key, params) in rows.items()}


def leave_one_out(make, clips) -> np.ndarray:
    """(n_clips, 2) z-RMSE of each held-out clip's speech frames, per feature."""
    from dam.evaluate.compare import predict_frames
    from dam.evaluate.metrics import speech_frames

    errors = []
    for i, (alignment, curves) in enumerate(clips):
        train = [c for j, c in enumerate(clips) if j != i]
        est = make().fit([a for a, _ in train], [c for _, c in train])
        pred = predict_frames(est, alignment, curves).values
        speech = speech_frames(curves.times, alignment)
        errors.append(np.sqrt(np.mean((pred[speech] - curves.values[speech]) ** 2, axis=0)))
    return np.array(errors)


def run(job):
    """One session in one condition: every method's leave-one-out errors and fit seconds."""
    seed, condition, args = job
    warnings.simplefilter("ignore")
    jitter, channel = conditions()[condition]
    with tempfile.TemporaryDirectory() as tmp:
        clips = session_clips(seed, args.clips, args.cut, jitter, channel, Path(tmp))
    out = {"seed": seed, "condition": condition, "clip_seconds": float(np.mean([c.duration for _, c in clips])),
           "train_seconds": float(np.mean([sum(c.duration for _, c in clips) - c.duration for _, c in clips])),
           "rows": {}}
    for label, (cls, params) in estimators(args).items():
        t0 = time.process_time()
        e = leave_one_out(lambda: cls(**params), clips)
        out["rows"][label] = {"z_rmse": e.tolist(), "seconds": time.process_time() - t0}
    return out


def table(results, conditions_) -> str:
    """Markdown: per condition and method the mean z-RMSE over sessions (per feature, the worst clip)."""
    labels = list(results[0]["rows"])
    lines = ["| condition | " + " | ".join(labels) + " |", "|---|" + "---|" * len(labels)]
    for cond in conditions_:
        runs = [r for r in results if r["condition"] == cond]
        cells = []
        for label in labels:
            e = np.array([r["rows"][label]["z_rmse"] for r in runs])          # (sessions, clips, 2)
            cells.append(f"{e.mean():.3f} ({e[..., 0].mean():.3f} / {e[..., 1].mean():.3f}; worst clip "
                         f"{e.mean(axis=2).max():.2f})")
        best = min(range(len(labels)), key=lambda k: float(cells[k].split()[0]))
        cells[best] = f"**{cells[best].split()[0]}** " + " ".join(cells[best].split()[1:])
        lines.append(f"| {cond} | " + " | ".join(cells) + " |")
    per_session = ["", "Per session (mean z-RMSE over clips):", "",
                   "| condition | seed | " + " | ".join(labels) + " |", "|---|---|" + "---|" * len(labels)]
    for r in results:
        per_session.append(f"| {r['condition']} | {r['seed']} | " + " | ".join(
            f"{np.mean(r['rows'][label]['z_rmse']):.3f}" for label in labels) + " |")
    against = []
    if "dam" in labels and len(labels) > 1:
        against = ["", "Against the default DAM's mean z-RMSE (95% interval, the clips resampled within each session):",
                   "", "| condition | " + " | ".join(m for m in labels if m != "dam") + " |",
                   "|---|" + "---|" * (len(labels) - 1)]
        for cond in conditions_:
            change = against_dam([r for r in results if r["condition"] == cond])
            against.append(f"| {cond} | " + " | ".join(f"{c:+.1%} ({lo:+.1%} .. {hi:+.1%})"
                                                        for c, lo, hi in change.values()) + " |")
    return "\n".join(lines + per_session + against)


def against_dam(runs, n_resamples: int = 2000, seed: int = 0) -> dict:
    """{method: (change, low, high)}: each other method's mean z-RMSE over ``runs``' clips relative
    to the default DAM's, minus 1, and its 95% interval over resamples of each session's clips
    (every method on the same draws)."""
    from dam.evaluate.metrics import bootstrap_weights

    # per session, each clip's z-RMSE averaged over the features
    per = {m: [np.mean(r["rows"][m]["z_rmse"], axis=1) for r in runs] for m in runs[0]["rows"]}
    draws = [bootstrap_weights(len(x), n_resamples, seed + s) for s, x in enumerate(per["dam"])]

    def means(m):
        """(1 + n_resamples,): the mean over sessions of their clips' mean, as run, then per resample."""
        return np.r_[np.mean([x.mean() for x in per[m]]),
                     np.mean([W @ x / len(x) for x, W in zip(per[m], draws)], axis=0)]

    ref = means("dam")
    out = {}
    for m in per:
        if m != "dam":
            c = means(m) / ref - 1
            out[m] = (float(c[0]), *(float(np.percentile(c[1:], q)) for q in (2.5, 97.5)))
    return out


def main(argv=None) -> None:
    args = parse_args(argv)
    if args.report is not None:
        saved = json.loads(args.report.read_text())
        print(table(saved["results"], saved["args"]["conditions"]))
        return
    jobs = [(seed, cond, args) for cond in args.conditions for seed in args.seeds]
    t0 = time.time()
    with ProcessPoolExecutor(max_workers=max(1, args.jobs)) as pool:
        results = []
        for r in pool.map(run, jobs):
            results.append(r)
            print(f"{r['condition']} seed {r['seed']}: {r['clip_seconds']:.2f} s clips, "
                  f"{r['train_seconds']:.0f} s to train on; " + ", ".join(
                      f"{k} {np.mean(v['z_rmse']):.3f}" for k, v in r["rows"].items()), flush=True)
    print(f"\n{len(jobs)} sessions in {time.time() - t0:.0f} s; z-RMSE on speech frames (lip opening / mouth width)\n")
    print(table(results, args.conditions))
    from crossmap.io.atomic import atomic_file

    with atomic_file(args.out, "w") as f:
        json.dump({"args": {k: str(v) if isinstance(v, Path) else v for k, v in vars(args).items()},
                   "features": FEATURES, "results": results}, f, indent=1)


if __name__ == "__main__":
    sys.exit(main())
