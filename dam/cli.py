"""The ``dam`` command line: a thin layer over the library (the lip-sync commands train, synth,
eval and compare in :mod:`dam.cli_lipsync`).

Bad input ends with exit code 2 and one line on stderr, never a traceback.

Examples::

    dam corpus --out corpus                      # 100 takes: 80 train, 20 test
    dam corpus --out small --takes 10 --seed 3 --character moss --fps 30
    dam corpus --out ict --takes 20 --character ../shared/external/ict-facekit
    dam corpus --out measured --fps 25 --channel --styles context   # what a user's tracker and aligner see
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
    dam compare measured --curves .measured.csv --textgrid .aligned.TextGrid --truth .truth.csv
    dam live tilly.dam.npz --audio line.wav --transcript line.txt --realtime --out line.csv --json
"""

from __future__ import annotations

import json
from pathlib import Path

from crossmap.cli import parser_from_doc, print_summary, run
from crossmap.cli_options import add_batch_options, check_outputs

from dam.cli_lipsync import add_lipsync

__all__ = ["main"]


def _cmd_corpus(args) -> None:
    from crossmap.characters import load_character

    from dam.actor.takes import write_corpus

    channel = _channel(args)   # checked before the rigs load
    character, actor = load_character(args.character), load_character(args.actor)

    manifest = write_corpus(args.out, n_takes=args.takes, seed=args.seed, character=character, actor=actor,
                            character_name=args.character, actor_name=args.actor, fps=args.fps,
                            label_swaps=args.label_swaps, styles=args.styles, channel=channel,
                            progress=not args.quiet)
    info = json.loads(Path(manifest).read_text())
    summary = {"manifest": str(manifest), "takes": len(info["takes"]), "train": len(info["train"]),
               "test": len(info["test"]), "train_minutes": round(info["train_duration_s"] / 60, 2)}
    print(json.dumps(summary) if args.json else
          f"wrote {summary['takes']} takes ({summary['train']} train, {summary['test']} test, "
          f"{summary['train_minutes']} min of training speech) -> {manifest}")


def _channel(args):
    """The measurement channel of ``dam corpus``: --channel's values, overridden one by one."""
    import dataclasses

    from dam.actor.channel import REALISTIC, Channel
    from dam.errors import DamError

    base = REALISTIC if args.channel else Channel()
    given = {f.name: getattr(args, f.name) for f in dataclasses.fields(Channel) if getattr(args, f.name) is not None}
    channel = dataclasses.replace(base, **given)
    if args.measure is not None and not channel.on:
        raise DamError("--measure chooses how the channel measures the curves: give --channel or a channel option")
    return channel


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
    p.add_argument("--styles", choices=("random", "context"), default="random",
                   help="articulation style of each phone occurrence: drawn at random (default) or from the "
                        "prosody: lexical stress, function words, the phrase's nuclear accent, speaking rate")
    g = p.add_argument_group(
        "measurement channel", "what a user's video tracker, retargeting and forced aligner make of each take, "
        "written beside the untouched truth as <id>.tracked.c3d, <id>.measured.csv (curves retargeted from the "
        "tracked capture) and <id>.aligned.TextGrid; train on them with --curves .measured.csv --textgrid "
        ".aligned.TextGrid and score with --truth .truth.csv (see dam/actor/channel.py)")
    g.add_argument("--channel", action="store_true",
                   help="switch it on with realistic values: --tracker-noise 0.7 --lost-frames 0.02 "
                        "--aligner-error 25 --short-pauses 0.06 --av-offset 20 (each can be overridden)")
    g.add_argument("--tracker-noise", type=float, metavar="MM",
                   help="RMS tracker noise per marker coordinate, temporally correlated (0.1 s AR(1), "
                        "a Lorentzian spectrum with its corner at 1.6 Hz)")
    g.add_argument("--lost-frames", type=float, metavar="FRACTION",
                   help="fraction of frames where the tracker loses the face, in runs of 0.1-0.5 s")
    g.add_argument("--aligner-error", type=float, metavar="MS",
                   help="mean absolute phone-boundary error (Laplace), snapped to 10 ms, phones >= 30 ms")
    g.add_argument("--short-pauses", type=float, metavar="P",
                   help="probability of a 40-70 ms pause split out at a word boundary inside a phrase")
    g.add_argument("--av-offset", type=float, metavar="MS",
                   help="standard deviation of the constant audio-visual offset of each take")
    g.add_argument("--measure", choices=("trained", "key-face"),
                   help="route retargeting the tracked captures: trained (fitted on the training takes' "
                        "truth, the default) or key-face (keys.c3d, no truth used)")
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

    add_lipsync(sub)
    from dam.live.cli import add_live_parser  # the subcommand and its options live in dam/live/cli.py

    add_live_parser(sub)

    p = sub.add_parser("demo", help="the whole pipeline on the bundled data, ending in OUT/index.html")
    p.add_argument("--out", default="out", help="output folder (default out/)")
    p.add_argument("--corpus", metavar="DIR", help="virtual-actor corpus to use (default OUT/corpus, made if missing)")
    p.add_argument("--takes", type=int, default=100, help="takes of a corpus it makes (default 100)")
    p.add_argument("--quiet", action="store_true", help="no progress display")
    p.add_argument("--json", action="store_true", help="print a JSON summary")
    p.set_defaults(func=_cmd_demo)
    return parser


def _cmd_demo(args) -> None:
    from dam.show.demo import run_demo

    summary = run_demo(args.out, corpus=args.corpus, takes=args.takes, progress=not args.quiet)
    print(json.dumps(summary) if args.json else f"open {summary['page']}")


def _cmd_align(args) -> None:
    from dam.speech.aligner import align, read_transcript
    from dam.phones.alignment import write_textgrid

    text = read_transcript(args.transcript) if args.transcript is not None else args.text
    result = align(args.audio, text, lexicon=args.lexicon, sample_rate=args.rate)
    # after the alignment, so a failed one says nothing about replacing its output
    check_outputs([args.out], [("the recording", args.audio), ("--transcript", args.transcript),
                               ("--lexicon", args.lexicon)], prog="dam")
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
