"""Learning curve: every lip-sync method against minutes of training speech, clean and measured.

For each condition (``clean``: the truth curves and true TextGrids; ``channel``: the curves
retargeted from a tracked capture and the TextGrids an aligner would give, ``dam corpus
--channel``), every method is trained on the first 5, 10, 20, 40 and 80 training takes of one
virtual-actor corpus and scored on the same 20 test takes (:func:`dam.evaluate.metrics.score`: NRMSE,
correlation, peak error on speech frames, bilabial closure on the character's lips), always
against the **truth** curves timed by the true phones; in the channel condition the methods
synthesize from the aligned TextGrids, as a user's would. Both conditions share one truth (the
channel draws its own random numbers), so their rows are paired.

The corpus's own **floor**: the best any model that knows only the phones and their timing can
do. Each test take is rendered ``--renders`` times with its phones and timing fixed and fresh
styles, target jitter and tremor (:func:`dam.actor.takes.articulation_frames`); the mean of
the renders is that best predictor, and its NRMSE against single renders (variance made unbiased,
``R / (R − 1)``) is the floor. Rendered again with each take's own styles kept, the floor shrinks
by the share of its error variance the styles cause. With the channel, a method sees aligned phones and
measured curves; its floor renders each test take with timing drawn given its aligned phones (the
channel's boundary error and offset drawn anew about them) and scores the renders' mean against
the truth: a predictor that knows the actor and the aligner's errors, so its NRMSE bounds from
above what any model of the aligned phones can reach (the true-timing floor bounds it from below).

How far each DAM lies below the best of the other methods, at each size, comes with the 95%
interval of a paired bootstrap over the 20 test takes (``--bootstrap`` resamples, every method
scored on the same ones: :func:`dam.evaluate.metrics.resampled_nrmse`): the sampling error of the
test set, which says whether two margins differ, not whether another corpus would give the same.

Examples::

    python benchmarks/dam_learning_curve.py                                   # everything (long)
    python benchmarks/dam_learning_curve.py --sizes 5 20 80 --methods dam mmm phone-mean --conditions channel
    python benchmarks/dam_learning_curve.py --dam-params '{"exponent": 0.6, "clamp": 0, "max_modes": 1}'
    python benchmarks/dam_learning_curve.py --cm-max-nfev 30 --fps 25 --styles context
"""

from __future__ import annotations

import argparse
import json
import os
import sys
import tempfile
import time
import warnings
from pathlib import Path

os.environ.setdefault("OMP_NUM_THREADS", "1")

import numpy as np  # noqa: E402

HERE = Path(__file__).resolve().parent
METHOD_NAMES = {"dam": "dam", "cohen-massaro": "cohen_massaro", "mmm": "mmm", "phone-mean": "phone_mean"}
#: condition -> (training curves, training phones, test phones): what every method trains on and
#: synthesizes from. ``test-timing`` and ``measured-curves`` split the channel's cost by cause: the
#: aligner's test phones alone, then the measured training curves too (still the true training phones).
CONDITIONS = {"clean": (".truth.csv", ".TextGrid", ".TextGrid"),
              "test-timing": (".truth.csv", ".TextGrid", ".aligned.TextGrid"),
              "measured-curves": (".measured.csv", ".TextGrid", ".aligned.TextGrid"),
              "channel": (".measured.csv", ".aligned.TextGrid", ".aligned.TextGrid")}
TITLES = {"clean": "clean (truth curves, true phones)",
          "test-timing": "truth curves and phones; aligned test phones",
          "measured-curves": "measured curves, true training phones; aligned test phones",
          "channel": "with the measurement channel (measured curves, aligned phones)"}


def parse_args(argv=None):
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--sizes", type=int, nargs="+", default=[5, 10, 20, 40, 80], help="training takes per run")
    p.add_argument("--methods", nargs="+", choices=list(METHOD_NAMES), default=list(METHOD_NAMES))
    p.add_argument("--conditions", nargs="+", choices=list(CONDITIONS), default=["clean", "channel"],
                   help="what the methods train on and synthesize from (default: clean channel)")
    p.add_argument("--dam-params", action="append", default=[], metavar="JSON",
                   help="a further DAM configuration (a row of its own); repeatable")
    p.add_argument("--cm-max-nfev", type=int, default=None,
                   help="Cohen-Massaro's function evaluations per control (default: the estimator's, 100)")
    p.add_argument("--fold-pauses", type=float, default=0.0, metavar="S",
                   help="every method's training and test phones with the pauses between speech phones "
                        "shorter than S seconds given to their neighbours (the DAM's short_pause, as a "
                        "front-end for all; rows labelled so; default 0: the phones as they are)")
    p.add_argument("--fps", type=float, default=30.0, help="corpus frame rate (default 30)")
    p.add_argument("--seed", type=int, default=0, help="corpus seed (default 0)")
    p.add_argument("--styles", choices=("random", "context"), default="random", help="the actor's styles")
    p.add_argument("--character", default="tilly")
    p.add_argument("--renders", type=int, default=20, help="renders per test take for the floor (0: no floor)")
    p.add_argument("--bootstrap", type=int, default=2000, metavar="N",
                   help="resamples of the test takes for each DAM's margin's interval (0: none)")
    p.add_argument("--corpus-dir", type=Path, help="keep the corpora here (reused when present)")
    p.add_argument("--out", type=Path, default=HERE / "dam_learning_curve", help="stem of the .json and .png")
    p.add_argument("--append", action="store_true",
                   help="add these rows to OUT.json (replacing rows of the same condition, size and method) "
                        "and redraw the picture with all of them")
    args = p.parse_args(argv)
    if max(args.sizes) > 80 or min(args.sizes) < 1:
        p.error("--sizes must lie in 1..80 (the corpus has 80 training takes)")
    return args


def make_corpus(folder: Path, args, channel) -> Path:
    from crossmap.characters import load_character

    from dam.actor.takes import write_corpus

    if (folder / "manifest.json").exists():
        return folder
    write_corpus(folder, n_takes=100, seed=args.seed, character=load_character(args.character),
                 actor=load_character("actor"), character_name=args.character, actor_name="actor", fps=args.fps,
                 styles=args.styles, channel=channel)
    return folder


def estimators(args) -> dict:
    from dam.evaluate.compare import METHODS

    out = {}
    for m in args.methods:
        key = METHOD_NAMES[m]
        params = {"max_nfev": args.cm_max_nfev} if key == "cohen_massaro" and args.cm_max_nfev else {}
        label = {"dam": "DAM", "cohen_massaro": "Cohen-Massaro", "mmm": "MMM", "phone_mean": "phone-mean"}[key]
        if params:
            label += f" (max_nfev {args.cm_max_nfev})"
        out[label] = METHODS[key](**params)
    for text in args.dam_params:
        out[f"DAM {text}"] = METHODS["dam"](**json.loads(text))
    return out


#: What a DAM row records of its model's settings: what the refitted folds chose.
CHOSEN = ("sigma_prior", "timebase", "boundary_error", "closure", "max_modes")
#: Pauses between speech phones shorter than this (s) are given back to their neighbours before the
#: floor through the channel draws the truth's timing: the channel splits out pauses of 40-70 ms
#: (``dam.actor.channel.PAUSE_S``, stretched by its boundary error), the truth's inner ones last >= 0.15 s.
FLOOR_SHORT_PAUSE = 0.1


def _renders(corpus, args, timing_of, styles_of):
    """The test takes and ``args.renders`` renders of each (:func:`dam.actor.takes.articulation_frames`),
    render ``r`` of take ``k`` timed by ``timing_of(k, take, rng)`` with the styles ``styles_of(take)``.

    Returns takes, renders ([take][r] Curves) and their means (per take Curves)."""
    from crossmap.core.curves import Curves

    from dam.actor.articulation import CHARACTER_PROFILE, to_weights
    from dam.actor.takes import articulation_frames
    from dam.phones.lexicon import Lexicon

    lexicon = Lexicon()
    takes = corpus.split("test")
    renders = []
    for k, take in enumerate(takes):
        sentence, controls = take.path(".txt").read_text().strip(), take.curves.controls
        rs = []
        for r in range(args.renders):
            rng = np.random.default_rng([args.seed, 7, k, r])
            X, P, _ = articulation_frames(sentence, timing_of(k, take, rng), args.fps, rng, lexicon=lexicon,
                                          styles=styles_of(take))
            rs.append(Curves(to_weights(X, P, controls, CHARACTER_PROFILE), controls, args.fps))
        renders.append(rs)
    return takes, renders, [_mean(rs) for rs in renders]


def _mean(curves):
    from crossmap.core.curves import Curves

    return Curves(np.mean([c.values for c in curves], axis=0), curves[0].controls, curves[0].fps)


def floor(corpus, args, rig, *, keep_styles: bool = False) -> dict:
    """The phone-and-timing floor of the test takes (see the module docstring); ``keep_styles``
    renders every take with the styles it was drawn with (only jitter and tremor anew), which
    leaves out the share of the floor the styles cause."""
    from dam.evaluate.metrics import score

    drawn = {e["id"]: e["styles"] for e in corpus.manifest["takes"]}
    takes, renders, means = _renders(corpus, args, lambda k, take, rng: take.alignment,
                                     lambda take: drawn[take.id] if keep_styles else args.styles)
    alignments, R = [t.alignment for t in takes], args.renders
    per = [score([rs[r] for rs in renders], means, alignments, rig=rig).mean() for r in range(R)]
    unbias = np.sqrt(R / (R - 1))
    return {"nrmse": float(np.mean([s["nrmse"] for s in per]) * unbias),
            "correlation": float(np.mean([s["correlation"] for s in per])),
            "peak_error": float(np.mean([s["peak_error"] for s in per]) * unbias),
            "closure_rate": float(np.mean([s["closure_rate"] for s in per])), "renders": R, "timing": "true"}


def floor_through_channel(corpus, args, rig, aligned, channel, shrinkage) -> dict:
    """The floor of a model that synthesizes from the aligned phones (see the module docstring): each
    render of a test take timed by a draw of the truth's timing given its ``aligned`` phones
    (:func:`dam.actor.channel.timing_given` with the corpus's ``channel``), the renders' mean scored
    against the truth, its NRMSE corrected for the renders' finite number. The draw leaves the
    durations' prior out, so this mean is a predictor, not the best one: its NRMSE bounds that floor
    from above (its correlation, peak error and closure are the mean's own). ``shrinkage``
    ((n_controls,) slope and intercept of the measured curves on the truth,
    :func:`retargeting_shrinkage`): the mean is also scored through them (``nrmse_shrunk``), an
    estimate of the best a model trained on the measured curves can learn."""
    from crossmap.core.curves import Curves

    from dam.actor.channel import timing_given
    from dam.evaluate.metrics import score
    from dam.phones.alignment import without_short_pauses

    given = [without_short_pauses(a, FLOOR_SHORT_PAUSE) for a in aligned]
    takes, renders, means = _renders(corpus, args, lambda k, take, rng: timing_given(given[k], channel, rng),
                                     lambda take: args.styles)
    R, h = args.renders, args.renders // 2
    firsts = [_mean(rs[:h]) for rs in renders]
    truth, alignments = [t.curves for t in takes], [t.alignment for t in takes]

    def corrected(transform):
        # the mean of R renders errs by their spread / R more than their expectation would, so from the
        # squared NRMSE of the means of all R and of the first h renders: (R·e_R − h·e_h) / (R − h)
        e_R, e_h = (score(truth, [Curves(transform(c.values), c.controls, c.fps) for c in m], alignments, rig=rig)
                    for m in (means, firsts))
        with np.errstate(invalid="ignore"):
            e = (R * e_R.nrmse ** 2 - h * e_h.nrmse ** 2) / (R - h)
        return float(np.nanmean(np.sqrt(np.maximum(e, 0.0)))), e_R

    nrmse, s = corrected(lambda values: values)
    slope, intercept = shrinkage
    return {"nrmse": nrmse, "nrmse_mean_of_renders": float(s.mean()["nrmse"]),
            "nrmse_shrunk": corrected(lambda values: values * slope + intercept)[0],
            **{k: float(v) for k, v in s.mean().items() if k != "nrmse"}, "renders": R, "timing": "aligned"}


def retargeting_shrinkage(folder: Path):
    """Per control, the slope and intercept of the measured training curves regressed on the truth:
    the retargeting's systematic error to first order ((n_controls,) each; a control constant in
    the truth: slope 0, the measured curves' mean)."""
    from dam.corpus import read_corpus

    pairs = zip(read_corpus(folder, curves=".measured.csv").pairs("train"), read_corpus(folder).pairs("train"))
    measured, truth = (np.vstack(v) for v in zip(*((m.values, t.values[:len(m.values)]) for (_, m), (_, t) in pairs)))
    fits = [np.polyfit(truth[:, k], measured[:, k], 1) if np.std(truth[:, k]) > 1e-12 else (0.0, measured[:, k].mean())
            for k in range(truth.shape[1])]
    return np.array([f[0] for f in fits]), np.array([f[1] for f in fits])


def run_condition(name: str, folder: Path, args, rig) -> list[dict]:
    from sklearn.base import clone

    from dam.corpus import read_corpus
    from dam.evaluate.metrics import bootstrap_weights, resampled_nrmse, score

    curves, train_phones, test_phones = CONDITIONS[name]
    corpus = read_corpus(folder, curves=curves, textgrid=train_phones)
    train = corpus.pairs("train", gaps=True)
    test_in = read_corpus(folder, curves=curves, textgrid=test_phones).pairs("test")   # what they synthesize from
    if args.fold_pauses:
        from dam.phones.alignment import without_short_pauses

        train, test_in = ([(without_short_pauses(a, args.fold_pauses), c) for a, c in pairs]
                          for pairs in (train, test_in))
    truth = read_corpus(folder).pairs("test")            # what they are scored against
    duration = {e["id"]: e["duration_s"] for e in corpus.manifest["takes"]}
    minutes_at = {n: round(sum(duration[i] for i in corpus.train[:n]) / 60, 3) for n in args.sizes}
    rows = []
    if name == "channel":   # what the channel costs by itself: the measured test curves against the truth
        s = score([c for _, c in truth], [c for _, c in test_in], [a for a, _ in truth], rig=rig).mean()
        rows.append({"condition": name, "takes": 0, "minutes": 0.0, "method": "(the measured test curves)",
                     **{k: (None if v is None else float(v)) for k, v in s.items()}, "fit_s": 0.0})
    for n in sorted(args.sizes):
        alignments, curves = zip(*train[:n])
        preds = {}
        for label, est in estimators(args).items():
            est = clone(est)
            if args.fold_pauses:
                label += f" (pauses < {args.fold_pauses:g} s folded for all)"
            t0 = time.process_time()
            with warnings.catch_warnings():
                warnings.simplefilter("ignore")
                try:
                    est.fit(list(alignments), list(curves))
                except Exception as e:          # a method that cannot train on this data is a result too
                    rows.append({"condition": name, "takes": n, "minutes": minutes_at[n], "method": label,
                                 "error": f"{type(e).__name__}: {e}"})
                    print(f"{name:8s} {n:3d} takes  {label:30s} FAILED {e}", flush=True)
                    continue
                seconds = time.process_time() - t0
                pred = [est.predict(a, c.fps, rig=rig) for (_, c), (a, _) in zip(truth, test_in)]
            preds[label] = pred
            s = score([c for _, c in truth], pred, [a for a, _ in truth], rig=rig).mean()
            rows.append({"condition": name, "takes": n, "minutes": minutes_at[n], "method": label,
                         **{k: (None if v is None else float(v)) for k, v in s.items()}, "fit_s": round(seconds, 1),
                         **({"chosen": {k: est.model_.settings[k] for k in CHOSEN}} if _is_dam(label) else {})})
            print(f"{name:8s} {n:3d} takes {minutes_at[n]:5.2f} min  {label:30s} NRMSE {s['nrmse']:.3f}  "
                  f"corr {s['correlation']:.3f}  peak {s['peak_error']:.4f}  closure "
                  f"{100 * (s['closure_rate'] or 0):5.1f}%  fit {seconds:6.1f} s", flush=True)
        others = [m for m in preds if not _is_dam(m)]
        if args.bootstrap and others:
            W = bootstrap_weights(len(truth), args.bootstrap, seed=args.seed)
            e = resampled_nrmse([c for _, c in truth], preds, [a for a, _ in truth], W)
            best = np.min([e[m] for m in others], axis=0)
            for r in rows:
                if r["condition"] == name and r["takes"] == n and _is_dam(r["method"]) and "error" not in r:
                    margin = 1 - e[r["method"]] / best
                    r["margin_interval"] = [float(np.percentile(margin, q)) for q in (2.5, 97.5)]
                    r["margin_resamples"], r["margin_against"] = args.bootstrap, sorted(others)
    return rows


def _is_dam(label: str) -> bool:
    """Whether a row's method is a DAM (the default's label or a ``--dam-params`` one's)."""
    return label.startswith("DAM")


def margins(rows, cond: str) -> list[str]:
    """Markdown: how far each DAM row lies below the best of the other methods at each size, with
    the 95% interval of the paired bootstrap over the test takes where the run made one."""
    mine = [r for r in rows if r["condition"] == cond and r["takes"] > 0 and "error" not in r]
    others = [r for r in mine if not _is_dam(r["method"])]
    sizes = sorted({r["takes"] for r in mine})
    out = []
    for method in dict.fromkeys(r["method"] for r in mine if _is_dam(r["method"])):
        cells = []
        for n in sizes:
            r = next((r for r in mine if r["method"] == method and r["takes"] == n), None)
            best = min((o["nrmse"] for o in others if o["takes"] == n), default=None)
            if r is None or best is None:
                cells.append("-")
                continue
            cell = f"{1 - r['nrmse'] / best:+.1%}"
            if r.get("margin_against") == sorted(o["method"] for o in others if o["takes"] == n):
                lo, hi = r["margin_interval"]
                cell += f" ({lo:+.1%} .. {hi:+.1%})"
            cells.append(cell)
        out.append(f"| {method} | " + " | ".join(cells) + " |")
    if not out:
        return []
    head = " | ".join(f"{n} takes" for n in sizes)
    return [f"\n{cond}, below the best of the other methods (95% interval, test takes resampled):\n",
            f"| method | {head} |", "|---|" + "---|" * len(sizes)] + out


def table(rows, floors) -> str:
    """Markdown: per condition and metric, one row per method and one column per training size;
    then the floor and the measured curves' own scores."""
    metrics = (("NRMSE", "nrmse", "{:.3f}"), ("correlation", "correlation", "{:.3f}"),
               ("peak error", "peak_error", "{:.4f}"), ("closure", "closure_rate", "{:.1%}"),
               ("fit s (CPU)", "fit_s", "{:.1f}"))
    out = []
    for cond in CONDITIONS:
        mine = [r for r in rows if r["condition"] == cond and r["takes"] > 0]
        if not mine:
            continue
        sizes = sorted({r["takes"] for r in mine})
        minutes = {r["takes"]: r["minutes"] for r in mine}
        for title, key, fmt in metrics:
            head = " | ".join(f"{n} takes ({minutes[n]:.1f} min)" for n in sizes)
            out += [f"\n{cond}, {title}:\n", f"| method | {head} |", "|---|" + "---|" * len(sizes)]
            for method in dict.fromkeys(r["method"] for r in mine):
                cells = []
                for n in sizes:
                    r = next((r for r in mine if r["method"] == method and r["takes"] == n), None)
                    cells.append("-" if r is None else "failed" if "error" in r else
                                 "-" if r[key] is None else fmt.format(r[key]))
                out.append(f"| {method} | " + " | ".join(cells) + " |")
        out += margins(rows, cond)
    out.append("")
    for r in rows:
        if r["takes"] == 0:
            out.append(f"{r['condition']}: {r['method']} against the truth: NRMSE {r['nrmse']:.3f}, correlation "
                       f"{r['correlation']:.3f}, peak error {r['peak_error']:.4f}, closure {r['closure_rate']:.1%}")
    for f in ({json.dumps(f, sort_keys=True): f for f in floors.values()}).values():
        if f.get("timing", "true") == "true":
            out.append(f"floor ({f['renders']} renders per test take, true timing): NRMSE {f['nrmse']:.3f}, "
                       f"correlation {f['correlation']:.3f}, peak error {f['peak_error']:.4f}, "
                       f"closure {f['closure_rate']:.1%}")
        else:
            out.append(f"floor through the channel ({f['renders']} renders per test take, timing drawn given the "
                       f"aligned phones): NRMSE at most {f['nrmse']:.3f}; the renders' mean: correlation "
                       f"{f['correlation']:.3f}, peak error {f['peak_error']:.4f}, closure {f['closure_rate']:.1%}")
        if "nrmse_shrunk" in f:
            out.append(f"that floor through the retargeting's shrinkage (measured = slope x truth + intercept per "
                       f"control, on the training takes): NRMSE {f['nrmse_shrunk']:.3f}")
        if "styles_share" in f:
            out.append(f"floor with each take's own styles kept (jitter and tremor anew): NRMSE "
                       f"{f['nrmse_styles_kept']:.3f}, so the styles cause {f['styles_share']:.1%} of the floor's "
                       f"error variance")
    failed = sorted({f"{r['method']}: {r['error']}" for r in rows if "error" in r})
    out += [f"failed: {f}" for f in failed]
    return "\n".join(out)


def plot(rows, floors, path: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    conditions = [c for c in CONDITIONS if any(r["condition"] == c for r in rows)]
    fig, axes = plt.subplots(1, len(conditions), figsize=(6 * len(conditions) + 3, 4.5), squeeze=False, sharey=True)
    for ax, cond in zip(axes[0], conditions):
        mine = [r for r in rows if r["condition"] == cond and "error" not in r and r["takes"] > 0]
        for r in rows:
            if r["condition"] == cond and r["takes"] == 0:
                ax.axhline(r["nrmse"], color="0.5", ls=":", lw=1, label="the measured test curves")
        for method in dict.fromkeys(r["method"] for r in mine):
            pts = sorted((r["minutes"], r["nrmse"]) for r in mine if r["method"] == method)
            ax.plot(*zip(*pts), marker="o", label=method)
        if cond in floors:
            true_timing = floors[cond].get("timing", "true") == "true"
            ax.axhline(floors[cond]["nrmse"], color="k", ls="--" if true_timing else "-.", lw=1,
                       label="floor (phones + timing)" if true_timing else "floor (aligned phones, upper bound)")
        ax.set_xscale("log")
        ax.set_xlabel("minutes of training speech")
        ax.set_title(TITLES[cond])
        ax.grid(True, which="both", alpha=0.3)
    axes[0][0].set_ylabel("test NRMSE against the truth (lower is better)")
    # beside the axes: inside, it hid the lines it names (the measured curves' level sits low)
    named = {}       # every panel's lines once each: the floors differ between panels
    for ax in axes[0]:
        for handle, label in zip(*ax.get_legend_handles_labels()):
            named.setdefault(label, handle)
    axes[0][-1].legend(named.values(), named.keys(), fontsize=8, loc="upper left", bbox_to_anchor=(1.02, 1.0),
                       borderaxespad=0)
    fig.tight_layout()
    from crossmap.io.atomic import atomic_file

    with atomic_file(path) as f:
        fig.savefig(f, dpi=110, format="png", bbox_inches="tight")   # the titles and the legend whole
    plt.close(fig)


def main(argv=None) -> int:
    from crossmap.characters import load_character

    from dam.actor.channel import REALISTIC, Channel
    from dam.checks import one_blas_thread

    args = parse_args(argv)
    rig = load_character(args.character)
    t_start = time.time()
    with tempfile.TemporaryDirectory() as scratch:
        root = args.corpus_dir or Path(scratch)
        # one corpus holds both conditions: the channel's files sit beside the untouched truth
        tag = f"lc-seed{args.seed}-{args.fps:g}fps-{args.styles}-{args.character}"
        needs_channel = any(c != "clean" for c in args.conditions)
        folder = make_corpus(root / (tag + ("-channel" if needs_channel else "")), args,
                             REALISTIC if needs_channel else Channel())
        print(f"corpus {folder} ready after {time.time() - t_start:.0f} s", flush=True)
        rows = []
        for cond in args.conditions:
            rows += one_blas_thread(run_condition)(cond, folder, args, rig)
        floors = {}
        if args.renders > 1:
            from dam.corpus import read_corpus

            corpus = read_corpus(folder)
            f, kept = floor(corpus, args, rig), floor(corpus, args, rig, keep_styles=True)
            # the share of the floor's error variance the styles cause
            f["styles_share"] = float(1 - (kept["nrmse"] / f["nrmse"]) ** 2)
            f["nrmse_styles_kept"] = kept["nrmse"]
            floors = {"clean": f}
            if needs_channel and args.styles == "context":
                # context styles are drawn from the sentence's phones, which an aligner's pauses change
                print("the floor through the channel is rendered with random styles only: not computed", flush=True)
            elif needs_channel:     # the conditions whose methods synthesize from the aligned phones
                aligned = [t.alignment for t in read_corpus(folder, textgrid=".aligned.TextGrid").split("test")]
                through = floor_through_channel(corpus, args, rig, aligned, Channel(**corpus.manifest["channel"]),
                                                retargeting_shrinkage(folder))
                floors.update({c: through for c in args.conditions if CONDITIONS[c][2] != ".TextGrid"})
    runs = [{"argv": sys.argv[1:], "date": time.strftime("%Y-%m-%d"), "wall_s": round(time.time() - t_start, 1),
             "load_average": os.getloadavg()}]
    if args.append and args.out.with_suffix(".json").exists():
        old = json.loads(args.out.with_suffix(".json").read_text())
        mine = {(r["condition"], r["takes"], r["method"]) for r in rows}
        rows = [r for r in old["rows"] if (r["condition"], r["takes"], r["method"]) not in mine] + rows
        # an older DAM row's interval was drawn against the other methods' rows of its run
        rerun = {(c, n) for c, n, m in mine if not _is_dam(m)}
        for r in rows:
            if (r["condition"], r["takes"]) in rerun and (r["condition"], r["takes"], r["method"]) not in mine:
                r.pop("margin_interval", None)
                r.pop("margin_against", None)
        floors, runs = floors or old["floor"], old["runs"] + runs
    print(table(rows, floors))
    meta = {"runs": runs, "rows": rows, "floor": floors}
    args.out.with_suffix(".json").write_text(json.dumps(meta, indent=1))
    plot(rows, floors, args.out.with_suffix(".png"))
    print(f"wall {runs[-1]['wall_s']} s; -> {args.out.with_suffix('.json')}, {args.out.with_suffix('.png')}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
