"""The lip-sync commands of ``dam`` (:mod:`dam.cli`): train, synth, eval and compare, each a thin
layer over the estimators, the corpus reader and the comparison.
"""

from __future__ import annotations

import json
from pathlib import Path

from crossmap.cli_options import add_writer_options, check_out_folder, check_outputs

__all__ = ["add_lipsync"]


#: --method spellings -> dam.evaluate.compare.METHODS keys
_METHODS = {"dam": "dam", "cohen-massaro": "cohen_massaro", "mmm": "mmm", "phone-mean": "phone_mean"}


def add_lipsync(sub) -> None:
    """The subcommands train, synth, eval and compare of the ``dam`` parser's ``sub``."""
    def corpus_options(p):
        p.add_argument("corpus", help="corpus folder: manifest.json (train/test ids), takes/<id>.TextGrid, "
                                      "takes/<id><SUFFIX> curves")
        p.add_argument("--curves", default=".truth.csv", metavar="SUFFIX",
                       help="suffix of the curve files (default .truth.csv; e.g. .retarget.csv, .measured.csv)")
        p.add_argument("--textgrid", default=".TextGrid", metavar="SUFFIX",
                       help="suffix of the phone files (default .TextGrid; e.g. .aligned.TextGrid)")

    def truth_option(p):
        p.add_argument("--truth", metavar="SUFFIX",
                       help="score against these curves (e.g. .truth.csv), timed by the takes' .TextGrid, "
                            "while synthesizing from --textgrid (default: score against --curves and --textgrid)")

    def rig_option(p, what):
        p.add_argument("--rig", help=f"character rig (path or name) {what}; default: the manifest's character")

    p = sub.add_parser("train", help="train a lip-sync model on a corpus's train takes")
    corpus_options(p)
    p.add_argument("--out", required=True, help="model file to write (.npz), atomically")
    p.add_argument("--method", choices=list(_METHODS), default="dam",
                   help="dam (default), cohen-massaro, mmm or phone-mean (each frame its phone's mean: the floor)")
    p.add_argument("--degree", type=int, help="DAM: animeme polynomial degree (default 3)")
    p.add_argument("--max-modes", type=int, help="DAM: most modes per phone (default 1)")
    _jobs_option(p)
    _params_option(p)
    p.add_argument("--quiet", action="store_true", help="no progress bar")
    p.add_argument("--json", action="store_true", help="print a JSON summary")
    p.set_defaults(func=_cmd_train)

    p = sub.add_parser("synth", help="lip-sync curves for a TextGrid, or for recorded speech")
    p.add_argument("model", help="model file (dam train)")
    speech = p.add_mutually_exclusive_group(required=True)
    speech.add_argument("--textgrid", metavar="FILE", help="phones to animate (TextGrid, a phones tier)")
    speech.add_argument("--audio", metavar="FILE", help="recorded speech, aligned first (WAV, FLAC, OGG)")
    given = p.add_mutually_exclusive_group()
    given.add_argument("--text", help="with --audio: the transcript as a string (default: recognized)")
    given.add_argument("--transcript", metavar="FILE", help="with --audio: the transcript as a UTF-8 text file")
    p.add_argument("--lexicon", metavar="FILE", help="with --audio: user pronunciations, CMUdict format")
    p.add_argument("--fps", type=float, help="frame rate of the curves (default: the model's training rate)")
    p.add_argument("--rig", help="character rig (path or name): clips to its ranges and brings its lips together "
                                 "over every bilabial, in place of a DAM's own closure keys (a DAM whose closure is "
                                 "'rig', see dam info, closes them only then; one trained with closure false "
                                 "never); needed for .glb")
    p.add_argument("--allow-missing-controls", action="store_true",
                   help="with --rig: write curves for a rig with controls the model never learned (left at 0)")
    add_writer_options(p)
    p.add_argument("--out", required=True,
                   help="curves to write; the suffix picks the format (.csv .npz .anim .glb .json); - is CSV on stdout")
    p.add_argument("--movie", metavar="OUT.mp4", help="also render the curves on --rig as a movie (.mp4, with the "
                                                       "--audio recording's sound; or .gif)")
    p.add_argument("--json", action="store_true", help="print a JSON summary (not with --out -)")
    p.set_defaults(func=_cmd_synth)

    p = sub.add_parser("eval", help="score a model on a corpus split (NRMSE, correlation, peaks, closures)")
    p.add_argument("model", help="model file (dam train)")
    corpus_options(p)
    p.add_argument("--split", choices=("train", "test"), default="test", help="takes to score (default test)")
    truth_option(p)
    rig_option(p, "for the bilabial closure rate")
    p.add_argument("--json", action="store_true", help="print JSON (per control too)")
    p.set_defaults(func=_cmd_eval)

    p = sub.add_parser("compare", help="train DAM, Cohen-Massaro, MMM and phone-mean on the train takes, "
                                       "score on the test takes")
    corpus_options(p)
    p.add_argument("--methods", nargs="+", choices=list(_METHODS), default=list(_METHODS),
                   help="methods to compare (default all four)")
    truth_option(p)
    rig_option(p, "for the closure rate and clipping")
    _jobs_option(p)
    _params_option(p)
    p.add_argument("--plot", metavar="OUT.png", help="write the paper's Figure 4 for the first test take")
    p.add_argument("--control", default="jawOpen", help="control of the plot (default jawOpen)")
    p.add_argument("--quiet", action="store_true", help="no progress bars")
    p.add_argument("--json", action="store_true", help="print JSON")
    p.set_defaults(func=_cmd_compare)


def _jobs_option(p) -> None:
    p.add_argument("--jobs", type=int, help="DAM: processes for the refits of its cross-validation and the EM of "
                                            "its controls (default 1; the model is the same whatever their number); "
                                            "dam compare also fits the other methods in another process meanwhile")


def _params_option(p) -> None:
    p.add_argument("--params", metavar="JSON",
                   help="DAM: any training parameters as a JSON object, e.g. "
                        "'{\"exponent\": 0.6, \"shrink_level\": 0.1, \"sigma_prior\": 10}'; without it the "
                        "shrinkage, the prior on the dominance widths and the timebase are chosen by "
                        "cross-validation over the takes (dam info MODEL.npz shows the choices)")


def _dam_params(args) -> dict:
    """The DAM parameters of --params, --degree, --max-modes and --jobs, checked against the estimator's."""
    from dam.errors import DamError
    from dam.model.dam import DAM

    params = {}
    if getattr(args, "params", None) is not None:
        try:
            params = json.loads(args.params)
        except json.JSONDecodeError as e:
            raise DamError(f"--params is not JSON ({e.msg} at character {e.pos})") from None
        if not isinstance(params, dict):
            raise DamError('--params must be a JSON object {"name": value, ...}')
    if getattr(args, "jobs", None) is not None and args.jobs < 1:
        raise DamError(f"--jobs must be >= 1, got {args.jobs}")
    params.update({k: v for k, v in (("degree", getattr(args, "degree", None)),
                                     ("max_modes", getattr(args, "max_modes", None)),
                                     ("n_jobs", getattr(args, "jobs", None))) if v is not None})
    unknown = sorted(set(params) - set(DAM().get_params()))
    if unknown:
        raise DamError(f"--params: DAM has no parameter(s) {', '.join(unknown)}; "
                       f"it has {', '.join(sorted(DAM().get_params()))}")
    return params


def _corpus_rig(corpus, rig: str | None):
    """The rig of ``--rig``, or the character the manifest names when this install has it (else None)."""
    from crossmap.characters import load_character
    from crossmap.errors import CrossmapError

    if rig is not None:
        return load_character(rig)
    name = corpus.manifest.get("character")
    if isinstance(name, str):
        try:
            return load_character(name)
        except CrossmapError:
            pass
    return None


def _cmd_train(args) -> None:
    from dam.corpus import read_corpus
    from dam.errors import DamError
    from dam.evaluate.compare import METHODS
    from dam.model.file import save_model

    method = _METHODS[args.method]
    params = _dam_params(args)
    if params and method != "dam":
        raise DamError("--degree, --max-modes, --jobs and --params apply to --method dam")
    if Path(args.out).suffix.lower() != ".npz":
        raise DamError(f"--out {args.out}: a model file is .npz")
    check_out_folder(args.out)
    check_outputs([args.out], [("the corpus", args.corpus)], prog="dam")
    estimator = METHODS[method](**params)
    corpus = read_corpus(args.corpus, curves=args.curves, textgrid=args.textgrid)
    pairs = corpus.pairs("train", progress=not args.quiet, gaps=True)
    alignments, curves = zip(*pairs)
    estimator.fit(list(alignments), list(curves), progress=not args.quiet)
    save_model(estimator, args.out)
    summary = {"out": str(args.out), "method": args.method, "n_takes": len(pairs),
               "n_frames": int(sum(c.n_frames for c in curves)), "controls": list(estimator.controls_)}
    if method == "dam":
        m = estimator.model_
        summary.update(n_phones=len(m.phones), n_modes=m.n_units,
                       relative_residual=round(m.training["relative_residual"], 6),
                       seconds=m.training["seconds"])
    if args.json:
        print(json.dumps(summary))
    else:
        extra = (f", {summary['n_phones']} phones, {summary['n_modes']} modes, relative residual "
                 f"{summary['relative_residual']:.4f}, {summary['seconds']:.1f} s" if method == "dam" else "")
        print(f"trained {args.method} on {summary['n_takes']} takes ({summary['n_frames']} frames, "
              f"{len(summary['controls'])} controls{extra}) -> {args.out}")


def _cmd_synth(args) -> None:
    import sys

    from crossmap.characters import load_character
    from crossmap.io import curves_options, save

    from dam.errors import DamError
    from dam.model.file import load_model

    if args.audio is None and (args.text is not None or args.transcript is not None or args.lexicon is not None):
        raise DamError("--text, --transcript and --lexicon go with --audio")
    if args.out == "-" and args.json:
        raise DamError("--json prints to stdout, where --out - writes the curves")
    if args.movie is not None:
        _check_movie(args.movie, args)
    rig = None if args.rig is None else load_character(args.rig)
    options = {} if args.out == "-" else curves_options(args.out, format=args.format, rig=rig, reduce=args.reduce,
                                                         time_unit=args.time_unit, node=args.node)
    if args.out == "-" and args.reduce is not None:
        raise DamError("--reduce applies to .anim .json .glb .gltf, not CSV on stdout")
    check_out_folder(args.out)
    check_outputs([args.out], [("the model", args.model), ("--textgrid", args.textgrid), ("--audio", args.audio),
                               ("--transcript", args.transcript), ("--lexicon", args.lexicon)], prog="dam")
    model = load_model(args.model)
    lacking = [] if rig is None else [c for c in model.controls_ if c not in rig.controls]
    if lacking:
        raise DamError(f"--rig {args.rig} lacks the model's controls {', '.join(lacking)}")
    unlearned = [] if rig is None else [c for c in rig.controls if c not in model.controls_]
    if unlearned and not args.allow_missing_controls:
        raise DamError(f"{args.model}: the model never learned {len(unlearned)} of --rig {args.rig}'s controls "
                       f"({', '.join(unlearned)}); they would stay at 0. Train on this rig's curves, or give "
                       "--allow-missing-controls")
    if args.textgrid is not None:
        from dam.phones.alignment import read_textgrid

        alignment = read_textgrid(args.textgrid)
    else:
        from dam.speech.aligner import align, read_transcript

        text = read_transcript(args.transcript) if args.transcript is not None else args.text
        alignment = align(args.audio, text, lexicon=args.lexicon)
    curves = model.predict(alignment, args.fps, rig=rig)
    if args.out == "-":
        save(curves, sys.stdout, format=args.format or "curves-csv")
        return
    save(curves, args.out, **options)
    summary = {"out": str(args.out), "n_frames": curves.n_frames, "fps": curves.fps, "n_phones": len(alignment),
               "duration_s": round(alignment.end, 3), "controls": list(curves.controls)}
    if args.movie is not None:
        from crossmap.viz import animate

        # the alignment, and so the curves, keep the recording's clock: its sound plays from curves.start
        animate(rig, curves, args.movie, audio=args.audio, title=Path(args.audio or args.textgrid).name,
                progress=not args.json)
        summary["movie"] = str(args.movie)
    print(json.dumps(summary) if args.json else
          f"synthesized {len(alignment)} phones, {curves.n_frames} frames at {curves.fps:g} fps -> {args.out}")


def _check_movie(movie: str, args) -> None:
    """``--movie`` is checked before the alignment and the synthesis, which take the time."""
    from crossmap.viz import MOVIE_SUFFIXES

    from dam.errors import DamError

    suffix = Path(movie).suffix.lower()
    if args.rig is None:
        raise DamError("--movie renders the curves on a character: give --rig")
    if suffix not in MOVIE_SUFFIXES:
        raise DamError(f"--movie {movie}: write {' or '.join(MOVIE_SUFFIXES)}, not {suffix or 'no suffix'!r}")
    if suffix == ".gif" and args.audio is not None:
        raise DamError(f"--movie {movie}: a .gif has no sound; write an .mp4 to hear --audio")
    check_out_folder(movie)


def _cmd_eval(args) -> None:
    from dam.corpus import read_corpus
    from dam.evaluate.compare import METHODS, format_table, predict_frames
    from dam.evaluate.metrics import score
    from dam.checks import check_controls
    from dam.model.file import load_model

    model = load_model(args.model)
    corpus = read_corpus(args.corpus, curves=args.curves, textgrid=args.textgrid)
    rig = _corpus_rig(corpus, args.rig)
    pairs, scored = _scoring_pairs(args, corpus, args.split)
    check_controls(model, pairs[0][1].controls)
    alignments, truths = [a for a, _ in scored], [c for _, c in scored]
    predictions = [predict_frames(model, a, t, rig=rig) for (a, _), t in zip(pairs, truths)]
    scores, truth = score(truths, predictions, alignments, rig=rig), score(truths, truths, alignments, rig=rig)
    name = next(m for m, cls in METHODS.items() if isinstance(model, cls))
    if args.json:
        print(json.dumps({"model": str(args.model), "split": args.split, "n_takes": len(pairs),
                          "method": name, **scores.as_dict(), "truth_closure_rate": truth.closure_rate}))
    else:
        print(f"{args.model} on the {len(pairs)} {args.split} takes of {args.corpus}:")
        print(format_table({name: scores}, truth))


def _scoring_pairs(args, corpus, split: str):
    """(pairs to synthesize from, pairs to score against) of a split: the same, or with --truth the
    truth curves and the true phones (.TextGrid)."""
    from dam.corpus import read_corpus

    pairs = corpus.pairs(split)
    if args.truth is None:
        return pairs, pairs
    return pairs, read_corpus(args.corpus, curves=args.truth).pairs(split)


def _cmd_compare(args) -> None:
    from dam.corpus import read_corpus
    from dam.evaluate.compare import METHODS, compare

    params = _dam_params(args)
    if args.plot is not None:
        check_out_folder(args.plot)
    corpus = read_corpus(args.corpus, curves=args.curves, textgrid=args.textgrid)
    rig = _corpus_rig(corpus, args.rig)
    train = corpus.pairs("train", progress=not args.quiet, gaps=True)
    test, truth = _scoring_pairs(args, corpus, "test")
    methods = {_METHODS[m]: METHODS[_METHODS[m]](**(params if m == "dam" else {})) for m in args.methods}
    result = compare(train, test, methods=methods, rig=rig, truth=truth, progress=not args.quiet, n_jobs=args.jobs)
    if args.plot is not None:
        result.plot(args.plot, control=args.control)
    if args.json:
        print(json.dumps({"corpus": str(args.corpus), "n_train_takes": len(train), **result.as_dict()}))
    else:
        print(f"trained on {len(train)} takes, scored on {len(test)} held-out takes of {args.corpus}:")
        print(result.table())
        if args.plot is not None:
            print(f"Figure 4 ({args.control}) -> {args.plot}")
