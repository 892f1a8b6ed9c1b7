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
"""

from __future__ import annotations

import json
from pathlib import Path

from crossmap.cli import parser_from_doc, print_summary, run

__all__ = ["main"]


def _cmd_corpus(args) -> None:
    from crossmap.characters import load_character

    from .actor.corpus import write_corpus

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
    from . import __version__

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
    p.add_argument("--jobs", type=int, default=1, help="worker processes of a local Dask cluster (default 1: in process)")
    p.add_argument("--scheduler", metavar="ADDRESS", help="run on an existing Dask cluster (tcp://host:8786)")
    p.add_argument("--resume", action="store_true", help="skip recordings whose TextGrid exists")
    p.add_argument("--lexicon", metavar="FILE", help="user pronunciations, CMUdict format")
    p.add_argument("--quiet", action="store_true", help="no progress bar")
    p.add_argument("--json", action="store_true", help="print the batch report as JSON")
    p.set_defaults(func=_cmd_align_batch)

    p = sub.add_parser("demo", help="the whole pipeline on the bundled data, ending in OUT/index.html")
    p.add_argument("--out", default="out", help="output folder (default out/)")
    p.add_argument("--corpus", metavar="DIR", help="virtual-actor corpus to use (default OUT/corpus, made if missing)")
    p.add_argument("--takes", type=int, default=100, help="takes of a corpus it makes (default 100)")
    p.add_argument("--quiet", action="store_true", help="no progress display")
    p.add_argument("--json", action="store_true", help="print a JSON summary")
    p.set_defaults(func=_cmd_demo)
    return parser


def _cmd_demo(args) -> None:
    from .demo import run_demo

    summary = run_demo(args.out, corpus=args.corpus, takes=args.takes, progress=not args.quiet)
    print(json.dumps(summary) if args.json else f"open {summary['page']}")


def _cmd_align(args) -> None:
    from .aligner import align, read_transcript
    from .alignment import write_textgrid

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

    from .aligner import align_item, batch_items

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
