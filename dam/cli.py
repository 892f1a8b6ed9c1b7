"""The ``dam`` command line: a thin layer over the library.

Bad input ends with exit code 2 and one line on stderr, never a traceback.

Examples::

    dam corpus --out corpus                      # 100 takes: 80 train, 20 test
    dam corpus --out small --takes 10 --seed 3 --character moss --fps 30
    dam corpus --out ict --takes 20 --character ../shared/external/ict-facekit
    dam info corpus/takes/take000.TextGrid       # phones, words, duration of an alignment
    dam align take1.wav --transcript take1.txt --out take1.TextGrid
    dam align take2.flac --out take2.TextGrid --json   # no transcript: recognized, then aligned
    dam align-batch recordings/ --out alignments/ --jobs 2 --resume
    dam train corpus --out tilly.dam.npz                     # DAM on the train takes' .truth.csv curves
    dam train studio/ --curves .retarget.csv --method mmm --out mmm.npz
    dam synth tilly.dam.npz --textgrid line.TextGrid --out line.anim --reduce 0.002
    dam synth tilly.dam.npz --audio line.wav --transcript line.txt --rig meshes/tilly --out line.glb
    dam synth tilly.dam.npz --audio line.wav --transcript line.txt --rig ict --out line.csv --movie line.mp4
    dam eval tilly.dam.npz corpus --json                     # scores on the test takes
    dam compare corpus --plot figure4.png                    # DAM vs Cohen-Massaro vs MMM
"""

from __future__ import annotations

import json
from pathlib import Path

from crossmap.cli import add_batch_options, parser_from_doc, print_summary, run

__all__ = ["main"]


def _cmd_corpus(args) -> None:
    from crossmap.characters import load_character

    from dam.actor.takes import write_corpus

    character, actor = load_character(args.character), load_character(args.actor)

    manifest = write_corpus(args.out, n_takes=args.takes, seed=args.seed, character=character, actor=actor,
                            character_name=args.character, actor_name=args.actor, fps=args.fps,
                            label_swaps=args.label_swaps, progress=not args.quiet)
    info = json.loads(Path(manifest).read_text())
    summary = {"manifest": str(manifest), "takes": len(info["takes"]), "train": len(info["train"]),
               "test": len(info["test"]), "train_minutes": round(info["train_duration_s"] / 60, 2)}
    print(json.dumps(summary) if args.json else
          f"wrote {summary['takes']} takes ({summary['train']} train, {summary['test']} test, "
          f"{summary['train_minutes']} min of training speech) -> {manifest}")


def _cmd_info(args) -> None:
    from crossmap.describe import describe
    from crossmap.io import load

    obj = load(args.path)
    print_summary(describe(obj), args.json, f"{type(obj).__name__.lower()} {args.path}")


def build_parser():
    from dam import __version__

    parser, sub = parser_from_doc("dam", __doc__, __version__)
    p = sub.add_parser("info", help="summary of a TextGrid (or any file crossmap reads)")
    p.add_argument("path", help=".TextGrid, or a rig, capture or curves file")
    p.add_argument("--json", action="store_true", help="print JSON")
    p.set_defaults(func=_cmd_info)

    p = sub.add_parser("corpus", help="generate the virtual actor's speech-capture corpus")
    p.add_argument("--out", required=True, help="output folder (replaced atomically)")
    p.add_argument("--takes", type=int, default=100, help="number of takes, one sentence each (default 100)")
    p.add_argument("--seed", type=int, default=0, help="random seed (default 0)")
    p.add_argument("--character", default="tilly", help="character rig name in meshes/ or a rig path (default tilly)")
    p.add_argument("--actor", default="actor", help="actor face rig name or path (default actor)")
    p.add_argument("--fps", type=float, default=60.0, help="capture frame rate (default 60)")
    p.add_argument("--label-swaps", type=float, default=0.0, metavar="P",
                   help="probability per take of a swapped-label fault (default 0)")
    p.add_argument("--quiet", action="store_true", help="no progress bar")
    p.add_argument("--json", action="store_true", help="print a JSON summary")
    p.set_defaults(func=_cmd_corpus)

    p = sub.add_parser("align", help="align recorded speech to its transcript (or to what is recognized)")
    p.add_argument("audio", help="WAV, FLAC, OGG, or raw 16-bit PCM (.raw/.pcm) at --rate Hz")
    given = p.add_mutually_exclusive_group()
    given.add_argument("--text", help="the transcript as a string")
    given.add_argument("--transcript", metavar="FILE", help="the transcript as a UTF-8 text file")
    p.add_argument("--out", required=True, help="TextGrid to write (tiers words, phones), atomically")
    p.add_argument("--lexicon", metavar="FILE", help="user pronunciations, CMUdict format (WORD  PH1 PH2 ...)")
    p.add_argument("--rate", type=int, help="sample rate of a raw PCM file (default 16000)")
    p.add_argument("--json", action="store_true", help="print how it was aligned as JSON")
    p.set_defaults(func=_cmd_align)

    p = sub.add_parser("align-batch", help="align every recording of a folder (with its .txt/.lab transcript)")
    p.add_argument("folder", help="recordings (.wav .flac .ogg .raw) with same-stem transcripts (.txt or .lab); "
                                  "a recording without one is recognized")
    p.add_argument("--out", required=True, help="folder for the TextGrids (created if its parent exists)")
    add_batch_options(p, "recordings")
    p.add_argument("--lexicon", metavar="FILE", help="user pronunciations, CMUdict format")
    p.add_argument("--quiet", action="store_true", help="no progress bar")
    p.add_argument("--json", action="store_true", help="print the batch report as JSON")
    p.set_defaults(func=_cmd_align_batch)

    _add_lipsync(sub)

    p = sub.add_parser("demo", help="the whole pipeline on the bundled data, ending in OUT/index.html")
    p.add_argument("--out", default="out", help="output folder (default out/)")
    p.add_argument("--corpus", metavar="DIR", help="virtual-actor corpus to use (default OUT/corpus, made if missing)")
    p.add_argument("--takes", type=int, default=100, help="takes of a corpus it makes (default 100)")
    p.add_argument("--quiet", action="store_true", help="no progress display")
    p.add_argument("--json", action="store_true", help="print a JSON summary")
    p.set_defaults(func=_cmd_demo)
    return parser


#: --method spellings -> dam.evaluate.compare.METHODS keys
_METHODS = {"dam": "dam", "cohen-massaro": "cohen_massaro", "mmm": "mmm"}


def _add_lipsync(sub) -> None:
    def corpus_options(p):
        p.add_argument("corpus", help="corpus folder: manifest.json (train/test ids), takes/<id>.TextGrid, "
                                      "takes/<id><SUFFIX> curves")
        p.add_argument("--curves", default=".truth.csv", metavar="SUFFIX",
                       help="suffix of the curve files (default .truth.csv; e.g. .retarget.csv)")

    def rig_option(p, what):
        p.add_argument("--rig", help=f"character rig (path or name) {what}; default: the manifest's character")

    p = sub.add_parser("train", help="train a lip-sync model on a corpus's train takes")
    corpus_options(p)
    p.add_argument("--out", required=True, help="model file to write (.npz), atomically")
    p.add_argument("--method", choices=list(_METHODS), default="dam", help="dam (default), cohen-massaro or mmm")
    p.add_argument("--degree", type=int, help="DAM: animeme polynomial degree (default 3)")
    p.add_argument("--max-modes", type=int, help="DAM: most modes per phone (default 3)")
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
    p.add_argument("--rig", help="character rig (path or name): clips to its ranges; needed for .glb")
    p.add_argument("--reduce", type=float, metavar="TOL", help="keyframe reduction tolerance (.anim .json .glb .gltf)")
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
    rig_option(p, "for the bilabial closure rate")
    p.add_argument("--json", action="store_true", help="print JSON (per control too)")
    p.set_defaults(func=_cmd_eval)

    p = sub.add_parser("compare", help="train DAM, Cohen-Massaro and MMM on the train takes, score on the test takes")
    corpus_options(p)
    p.add_argument("--methods", nargs="+", choices=list(_METHODS), default=list(_METHODS),
                   help="methods to compare (default all three)")
    rig_option(p, "for the closure rate and clipping")
    _params_option(p)
    p.add_argument("--plot", metavar="OUT.png", help="write the paper's Figure 4 for the first test take")
    p.add_argument("--control", default="jawOpen", help="control of the plot (default jawOpen)")
    p.add_argument("--quiet", action="store_true", help="no progress bars")
    p.add_argument("--json", action="store_true", help="print JSON")
    p.set_defaults(func=_cmd_compare)


def _params_option(p) -> None:
    from dam.model.dam import CV_SELECTED

    p.add_argument("--params", metavar="JSON",
                   help="DAM: any training parameters as a JSON object, e.g. "
                        f"'{json.dumps(CV_SELECTED)}' (dam.model.dam.CV_SELECTED: the cross-validated "
                        "choice on the virtual actor, benchmarks/dam_select.py)")


def _dam_params(args) -> dict:
    """The DAM parameters of --params, --degree and --max-modes, checked against the estimator's."""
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
    params.update({k: v for k, v in (("degree", getattr(args, "degree", None)),
                                     ("max_modes", getattr(args, "max_modes", None))) if v is not None})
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


def _check_out_folder(out: str) -> None:
    """Long work writes at the end: refuse an output whose folder is missing before doing it."""
    from crossmap.errors import FileAccessError

    if out != "-" and not Path(out).resolve().parent.is_dir():
        raise FileAccessError(out, "its folder does not exist")


def _cmd_train(args) -> None:
    from dam.corpus import read_corpus
    from dam.errors import DamError
    from dam.evaluate.compare import METHODS
    from dam.model.file import save_model

    method = _METHODS[args.method]
    params = _dam_params(args)
    if params and method != "dam":
        raise DamError("--degree, --max-modes and --params apply to --method dam")
    if Path(args.out).suffix.lower() != ".npz":
        raise DamError(f"--out {args.out}: a model file is .npz")
    _check_out_folder(args.out)
    estimator = METHODS[method](**params)
    corpus = read_corpus(args.corpus, curves=args.curves)
    pairs = corpus.pairs("train", progress=not args.quiet)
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
    options = {} if args.out == "-" else curves_options(args.out, reduce=args.reduce, rig=rig)
    if args.out == "-" and args.reduce is not None:
        raise DamError("--reduce applies to .anim .json .glb .gltf, not CSV on stdout")
    _check_out_folder(args.out)
    model = load_model(args.model)
    lacking = [] if rig is None else [c for c in model.controls_ if c not in rig.controls]
    if lacking:
        raise DamError(f"--rig {args.rig} lacks the model's controls {', '.join(lacking)}")
    if args.textgrid is not None:
        from dam.phones.alignment import read_textgrid

        alignment = read_textgrid(args.textgrid)
    else:
        from dam.speech.aligner import align, read_transcript

        text = read_transcript(args.transcript) if args.transcript is not None else args.text
        alignment = align(args.audio, text, lexicon=args.lexicon)
    curves = model.predict(alignment, args.fps, rig=rig)
    if args.out == "-":
        save(curves, sys.stdout, format="curves-csv")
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
    _check_out_folder(movie)


def _cmd_eval(args) -> None:
    from dam.corpus import read_corpus
    from dam.evaluate.compare import METHODS, format_table
    from dam.evaluate.metrics import score
    from dam.checks import check_controls
    from dam.model.file import load_model

    model = load_model(args.model)
    corpus = read_corpus(args.corpus, curves=args.curves)
    rig = _corpus_rig(corpus, args.rig)
    pairs = corpus.pairs(args.split)
    check_controls(model, pairs[0][1].controls)
    alignments, truths = [a for a, _ in pairs], [c for _, c in pairs]
    predictions = [model.predict(a, c.fps, rig=rig) for a, c in pairs]
    scores, truth = score(truths, predictions, alignments, rig=rig), score(truths, truths, alignments, rig=rig)
    name = next(m for m, cls in METHODS.items() if isinstance(model, cls))
    if args.json:
        print(json.dumps({"model": str(args.model), "split": args.split, "n_takes": len(pairs),
                          "method": name, **scores.as_dict(), "truth_closure_rate": truth.closure_rate}))
    else:
        print(f"{args.model} on the {len(pairs)} {args.split} takes of {args.corpus}:")
        print(format_table({name: scores}, truth))


def _cmd_compare(args) -> None:
    from dam.corpus import read_corpus
    from dam.evaluate.compare import METHODS, compare

    params = _dam_params(args)
    if args.plot is not None:
        _check_out_folder(args.plot)
    corpus = read_corpus(args.corpus, curves=args.curves)
    rig = _corpus_rig(corpus, args.rig)
    train, test = corpus.pairs("train", progress=not args.quiet), corpus.pairs("test")
    methods = {_METHODS[m]: METHODS[_METHODS[m]](**(params if m == "dam" else {})) for m in args.methods}
    result = compare(train, test, methods=methods, rig=rig, progress=not args.quiet)
    if args.plot is not None:
        result.plot(args.plot, control=args.control)
    if args.json:
        print(json.dumps({"corpus": str(args.corpus), "n_train_takes": len(train), **result.as_dict()}))
    else:
        print(f"trained on {len(train)} takes, scored on {len(test)} held-out takes of {args.corpus}:")
        print(result.table())
        if args.plot is not None:
            print(f"Figure 4 ({args.control}) -> {args.plot}")


def _cmd_demo(args) -> None:
    from dam.show.demo import run_demo

    summary = run_demo(args.out, corpus=args.corpus, takes=args.takes, progress=not args.quiet)
    print(json.dumps(summary) if args.json else f"open {summary['page']}")


def _cmd_align(args) -> None:
    from dam.speech.aligner import align, read_transcript
    from dam.phones.alignment import write_textgrid

    text = read_transcript(args.transcript) if args.transcript is not None else args.text
    result = align(args.audio, text, lexicon=args.lexicon, sample_rate=args.rate)
    write_textgrid(result, args.out)
    info = result.info
    if args.json:
        print(json.dumps({"out": str(args.out), "n_phones": len(result), "n_words": len(result.words),
                          **info.to_dict()}))
    else:
        how = "recognized" if info.recognized else "transcript"
        retry = f", retried with beam {info.beams[0]:g}" if info.retried else ""
        print(f"aligned {len(result.words)} words, {len(result)} phones over {info.duration:.2f} s "
              f"({how}{retry}) -> {args.out}")


def _cmd_align_batch(args) -> None:
    import functools

    from crossmap.batch import run_batch

    from dam.speech.batch import align_item, batch_items

    from crossmap.validation import writing

    items = batch_items(args.folder, args.out)
    with writing(args.out):
        Path(args.out).mkdir(exist_ok=True)
    task = functools.partial(align_item, lexicon=None if args.lexicon is None else str(Path(args.lexicon).resolve()))
    report = run_batch(task, items, jobs=args.jobs, scheduler=args.scheduler, resume=args.resume,
                       progress=not args.quiet, desc="recordings")
    print(json.dumps(report.to_dict()) if args.json else report.summary())
    return 1 if report.failed else 0


def main(argv=None) -> int:
    args = build_parser().parse_args(argv)
    return run(args.func, args, "dam")


if __name__ == "__main__":
    raise SystemExit(main())
