"""The ``crossmap`` command line: a thin layer over the library.

Bad input ends with exit code 2 and one line on stderr, never a traceback; warnings are one line
too. ``--out -`` writes to stdout where a command writes one file.

Examples::

    crossmap characters --out meshes
    crossmap characters --out meshes --ict ../shared/external/ict-facekit
    crossmap rig info meshes/actor
    crossmap rig info ../shared/external/ict-facekit --json
    crossmap rig convert meshes/actor actor.glb
    crossmap rig info blender_export/ --units m
    crossmap capture info take.c3d --up z
    crossmap capture info clip.npz
    crossmap capture convert vicon.c3d take.trc --up z
    crossmap capture convert take.csv take.livelink.csv
    crossmap retarget clip.npz --rig meshes/actor --out clip.csv
    crossmap retarget webcam.csv --rig meshes/tilly --prior my_curves/*.csv --out webcam.anim
    crossmap retarget take.c3d --rig meshes/tilly --out take.csv --report take-report
    crossmap retarget take.c3d --rig meshes/tilly --keys corpus/keys.json --out take.anim --json
    crossmap retarget corpus/takes --rig meshes/tilly --mapper tilly.npz --out curves/ --jobs 2
    crossmap train a.c3d b.c3d --curves a.truth.csv b.truth.csv --rig meshes/tilly --out tilly.npz
    crossmap keys rom.c3d --rig meshes/actor --count 12 --out keys.json
    crossmap track webcam.mp4 --out clip.npz --audio clip.wav
"""

from __future__ import annotations

import argparse
import json
import os
import signal
import sys
import warnings

from crossmap.cli_assets import add_capture_commands, add_rig_commands
from crossmap.cli_options import (UP_HELP, add_batch_options, add_capture_options, add_labels_option,
                                  add_solve_options, add_units_option, add_writer_options, check_outputs,
                                  print_summary)
from crossmap.errors import CrossmapError, FileAccessError

__all__ = ["main", "run", "parser_from_doc", "print_summary"]

def _cmd_characters(args) -> None:
    from crossmap.characters import build_all

    if args.ict is not None:  # the realistic face, from a copy of ICT-FaceKit
        from crossmap.characters.ictface import ICT_NAME, write_ict

        built = {ICT_NAME: write_ict(args.ict, os.path.join(args.out, ICT_NAME), preview=not args.no_preview)}
    else:
        built = build_all(args.out, args.only, preview=not args.no_preview)
    for name, rig in built.items():
        print(f"{name}: {rig.n_verts} vertices, {len(rig.F)} faces, {rig.n_controls} controls "
              f"-> {os.path.join(args.out, name)}")


def _overrides(args) -> tuple:
    from crossmap.retarget.job import OVERRIDES

    return tuple((k, getattr(args, k)) for k in OVERRIDES if getattr(args, k) is not None)


def _cmd_retarget(args) -> int:
    from pathlib import Path

    from crossmap.retarget.job import RetargetJob, retarget_file

    job = RetargetJob(rig=args.rig, keys=args.keys, mapper=args.mapper, overrides=_overrides(args),
                      units=args.units, up=args.up, rig_units=args.rig_units, reduce=args.reduce,
                      max_residual=args.max_residual, progress=not args.quiet, labels=args.labels,
                      correspondence=args.correspondence, anchors=args.anchors, region=args.region,
                      format=args.format, time_unit=args.time_unit, node=args.node, prior=tuple(args.prior or ()),
                      no_prior=args.no_prior, face_width=args.face_width)
    if len(args.captures) > 1 or Path(args.captures[0]).is_dir():
        return _retarget_batch(args, job)
    job.save_options(args.out)  # a bad --out or writer flag fails before any work
    check_outputs([args.out, args.report], [("the capture", args.captures[0]), *job.inputs()])
    info, over = retarget_file(job, args.captures[0], args.out, report=args.report)
    if args.json:
        print(json.dumps(info, indent=1))
    else:
        res = info["residual_mm"]
        print(f"wrote {args.out}: {info['n_frames']} frames, {len(info['controls'])} controls ({info['route']} route); "
              f"residual RMS {res['rms']} mm, worst frame {res['worst_frame']} at {res['frame_rms_max']} mm; "
              f"{len(info['flagged_frames'])} flagged frames" + (f"; report {args.report}" if args.report else ""),
              file=sys.stderr)
    if over:
        print(f"crossmap: {over}", file=sys.stderr)
        return 1
    return 0


def _retarget_batch(args, job) -> int:
    import functools
    from pathlib import Path

    from crossmap.batch import BatchInterrupted, plan, run_batch
    from crossmap.retarget.job import batch_task, report_folder

    out = Path(args.out)
    if out.exists() and not out.is_dir() or not out.exists() and out.suffix:
        raise CrossmapError(f"--out {args.out}: several captures are written into a folder, one file per take; "
                            "give an existing folder or a new folder's name without a suffix "
                            f"(the files' format comes from --suffix, now {args.suffix})")
    job.save_options(out / f"x{args.suffix}")   # fails before any work
    items = plan(args.captures, args.out, suffix=args.suffix, pattern=args.pattern)
    reports = [report_folder(args.report, it.input) for it in items] if args.report else []
    check_outputs([it.output for it in items] + reports, [("a capture", it.input) for it in items] + job.inputs(),
                  skip_existing=args.resume)
    out.mkdir(exist_ok=True)
    if args.report:
        Path(args.report).mkdir(exist_ok=True)
    try:
        report = run_batch(functools.partial(batch_task, job=job, report_root=args.report), items, jobs=args.jobs,
                           scheduler=args.scheduler, resume=args.resume, progress=not args.quiet, desc="takes")
    except BatchInterrupted as e:
        raise KeyboardInterrupt(f"{len(e.report.done)} of {e.total} takes finished this run ({len(e.report.skipped)} "
                                "skipped as done before); the same command with --resume continues") from None
    if args.json:
        print(json.dumps(report.to_dict(), indent=1))
    print(report.summary(), file=sys.stderr)
    return 0 if report.ok else 1



def _cmd_train(args) -> int:
    from pathlib import Path

    from crossmap.core.curves import Curves
    from crossmap.io import load_as, load_rig, save
    from crossmap.mapper.estimator import CrossMapper
    from crossmap.retarget.job import load_capture

    if Path(args.out).suffix.lower() != ".npz":
        raise CrossmapError(f"{args.out}: a mapper is written as .npz")
    if len(args.captures) != len(args.curves):
        raise CrossmapError(f"{len(args.captures)} captures but {len(args.curves)} curve files; give one curve "
                            "file per capture, in the same order")
    check_outputs([args.out], [("a capture", c) for c in args.captures] + [("a curves file", c) for c in args.curves]
                  + [("--rig", args.rig), ("--labels", args.labels)])
    rig = load_rig(args.rig, **({"units": args.rig_units} if args.rig_units else {}))
    captures = [load_capture(p, args.units, args.up, args.labels) for p in args.captures]
    curves = [load_as(p, Curves) for p in args.curves]
    mapper = CrossMapper(rig=rig, route="trained", cv=args.cv,
                         head_markers=args.head_markers.split(",") if args.head_markers else None,
                         **dict(_overrides(args))).fit(captures, curves)
    save(mapper, args.out)
    print(f"wrote {args.out}: trained on {len(captures)} takes ({sum(c.n_frames for c in captures)} frames), "
          f"{len(mapper.labels_)} markers, {len(mapper.solved_)} of {rig.n_controls} controls; ridge weight "
          f"{mapper.alpha_:.3g}, cross-validated error {mapper.cv_mse_ ** 0.5:.3g} per control", file=sys.stderr)
    return 0


def _cmd_keys(args) -> int:
    import os
    from pathlib import Path

    from crossmap.io import load_rig, save
    from crossmap.mapper.proposals import propose_keys
    from crossmap.markers.correspond import head_rigid_labels
    from crossmap.retarget.job import load_capture

    if Path(args.out).suffix.lower() != ".json":
        raise CrossmapError(f"{args.out}: a key-face file is written as .json")
    check_outputs([args.out], [("the capture", args.capture), ("--rig", args.rig), ("--labels", args.labels)])
    capture = load_capture(args.capture, args.units, args.up, args.labels)
    rig = load_rig(args.rig) if args.rig else None
    rigid = [capture.labels.index(label) for label in head_rigid_labels(
        capture, rig, head_markers=args.head_markers.split(",") if args.head_markers else None)]
    name = os.path.relpath(Path(args.capture).resolve(), Path(args.out).resolve().parent)
    keys = propose_keys(capture, rigid, args.count, neutral_frame=args.neutral_frame, seed=args.seed,
                        capture_name=name)
    save(keys, args.out)
    frames = ", ".join(f"{k}={v[0]}" for k, v in keys.controls.items())
    print(f"wrote {args.out}: neutral frame {keys.neutral[0]}; proposals {frames}. Sculpt a shape for each and "
          "rename key0, key1, ... to the character's control names.", file=sys.stderr)
    return 0


def _cmd_track(args) -> int:
    from crossmap.track import extract_audio, track_video

    track_video(args.video, args.out, python=args.python, fps=args.fps)
    print(f"wrote {args.out}", file=sys.stderr)
    if args.audio:
        extract_audio(args.video, args.audio)
        print(f"wrote {args.audio}", file=sys.stderr)
    return 0


def parser_from_doc(prog: str, doc: str, version: str) -> tuple[argparse.ArgumentParser, argparse._SubParsersAction]:
    """A parser whose description is the module docstring's first line and whose epilog is its
    ``Examples::`` block (when it has one), with ``--version``, and its sub-command group."""
    _, has_examples, examples = doc.partition("Examples::")
    parser = argparse.ArgumentParser(prog=prog, description=doc.strip().split("\n")[0],
                                     epilog="examples:" + examples if has_examples else None,
                                     formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--version", action="version", version=f"{prog} {version}")
    return parser, parser.add_subparsers(dest="command", required=True)


def build_parser() -> argparse.ArgumentParser:
    from crossmap import __version__
    from crossmap.characters import CHARACTERS

    parser, sub = parser_from_doc("crossmap", __doc__, __version__)

    p = sub.add_parser("characters", help="build the procedural characters (OBJ folders + previews)")
    p.add_argument("--out", default="meshes", help="output folder (default: meshes)")
    p.add_argument("--only", nargs="*", choices=sorted(CHARACTERS), help="build only these")
    p.add_argument("--no-preview", action="store_true", help="skip the preview renders")
    p.add_argument("--ict", metavar="FOLDER", help="instead, build OUT/ict from an ICT-FaceKit folder (the realistic "
                                                   "face: its speech expressions, the 40 marker sites)")
    p.set_defaults(func=_cmd_characters)

    add_rig_commands(sub)
    add_capture_commands(sub)
    _add_retarget(sub)
    _add_train(sub)
    _add_keys(sub)
    p = sub.add_parser("track", help="a video through MediaPipe Face Mesh into a landmark track (.npz)",
                       description="Track the face in a video with MediaPipe Face Mesh, run in its own tool "
                                   "environment (`make mediapipe`: mediapipe 0.10.21 pins numpy < 2), into the "
                                   "MediaPipe .npz that `crossmap retarget` reads; --audio also extracts the "
                                   "sound as 16 kHz WAV for `dam align`.")
    p.add_argument("video", help="the video file")
    p.add_argument("--out", required=True, metavar="CLIP.npz", help="the landmark track to write")
    p.add_argument("--audio", metavar="CLIP.wav", help="also write the video's audio here")
    p.add_argument("--fps", type=float, help="frame rate, overriding the video's")
    p.add_argument("--python", help="the tool environment's python (default $CROSSMAP_MEDIAPIPE_PYTHON or "
                                    ".tools/mediapipe-venv/bin/python)")
    p.set_defaults(func=_cmd_track)
    return parser


def _add_retarget(sub) -> None:
    p = sub.add_parser("retarget", help="captured markers or vertex tracks -> the rig's control curves",
                       description="Retarget captures onto a rig: geometric by default (markers on the rig's "
                                   "sites or vertices), the key-face route with --keys, a trained mapper with "
                                   "--mapper. Several captures or a folder run as a batch into the --out folder.")
    p.add_argument("captures", nargs="+", metavar="CAPTURE", help="capture file(s) (.c3d .trc .csv .npz) or a folder")
    p.add_argument("--rig", required=True, help="the character rig (OBJ folder, .glb/.gltf, .npz)")
    route = p.add_mutually_exclusive_group()
    route.add_argument("--keys", metavar="KEYS.json", help="key-face file: the key-face (cross-mapping) route")
    route.add_argument("--mapper", metavar="M.npz", help="mapper file from `crossmap train`")
    p.add_argument("--out", required=True,
                   help="output curves (.csv .npz .json .anim .glb .gltf); a folder for several captures")
    p.add_argument("--report", metavar="DIR", help="write a report folder (for several captures: one per take)")
    p.add_argument("--max-residual", type=float, metavar="MM",
                   help="exit 1 (after writing) when any frame's RMS marker residual exceeds MM")
    p.add_argument("--json", action="store_true", help="print a JSON summary")
    add_writer_options(p)
    p.add_argument("--correspondence", choices=("auto", "labels", "vertices", "closest"), default="auto",
                   help="geometric route: how markers find the rig: by label or 'v<index>' track (auto, the "
                        "default), or by closest points on the rig's neutral (closest: a guess, asked for)")
    p.add_argument("--anchors", metavar="LANDMARKS.json",
                   help="--correspondence closest: JSON object of capture label -> rig vertex index")
    p.add_argument("--region", metavar="NAME", help="--correspondence closest: the rig region the capture covers")
    add_solve_options(p)
    add_capture_options(p)
    prior = p.add_mutually_exclusive_group()
    prior.add_argument("--prior", nargs="+", metavar="CURVES",
                       help="geometric route: curve files whose control combinations the solve favours (a Gaussian "
                            "prior; default for video-tracker landmarks: the virtual actor's)")
    prior.add_argument("--no-prior", action="store_true", help="geometric route: solve video-tracker landmarks without a prior")
    p.add_argument("--face-width", type=float, metavar="CM",
                   help="MediaPipe tracks: the face's width in cm, landmarks 234 to 454 (default 13.5)")
    add_batch_options(p, "takes", prefix="batch: ")
    p.add_argument("--suffix", default=".csv", help="batch: the outputs' suffix, which picks their format (.csv)")
    p.add_argument("--pattern", default="*.c3d", help="batch: the captures of a folder (default *.c3d)")
    p.add_argument("--quiet", action="store_true", help="no progress bars")
    p.set_defaults(func=_cmd_retarget)


def _add_train(sub) -> None:
    p = sub.add_parser("train", help="learn a mapper from captures whose control curves are known")
    p.add_argument("captures", nargs="+", metavar="CAPTURE", help="training captures")
    p.add_argument("--curves", nargs="+", required=True, metavar="CSV", help="their known curves, in the same order")
    p.add_argument("--rig", required=True, help="the character rig")
    p.add_argument("--out", required=True, metavar="M.npz", help="the mapper file to write")
    p.add_argument("--cv", type=int, default=5, help="cross-validation folds of whole takes (default 5)")
    p.add_argument("--head-markers", metavar="LABELS", help="comma-separated head-rigid markers (default: the rig's)")
    add_solve_options(p)
    add_capture_options(p)
    p.set_defaults(func=_cmd_train)


def _add_keys(sub) -> None:
    p = sub.add_parser("keys", help="propose key faces (representative lip shapes) of a capture to sculpt",
                       description="Cluster a capture's stabilized frames and write a key-face file proposing "
                                   "COUNT frames, named key0, key1, ... in time order: sculpt a shape for each, "
                                   "then rename the entries to the character's control names.")
    p.add_argument("capture", help="capture file")
    p.add_argument("--count", type=int, required=True, metavar="K", help="key faces to propose")
    p.add_argument("--out", required=True, metavar="KEYS.json", help="the key-face file to write")
    p.add_argument("--rig", help="rig whose head-rigid sites name the head-rigid markers")
    p.add_argument("--head-markers", metavar="LABELS", help="comma-separated head-rigid markers (instead of --rig)")
    p.add_argument("--neutral-frame", type=int, metavar="N", help="the neutral frame (default: the first with "
                                                                   "the most visible markers)")
    p.add_argument("--seed", type=int, default=0, help="k-means seed (default 0)")
    add_units_option(p, "capture")
    p.add_argument("--up", choices=("y", "z"), default="y", help=UP_HELP)
    add_labels_option(p)
    p.set_defaults(func=_cmd_keys)


class Terminated(BaseException):
    """SIGTERM, raised like KeyboardInterrupt so every ``finally`` and atomic write cleans up."""


def _terminate(signum, frame):
    raise Terminated()


def _line(message) -> str:
    """A message on one line (a library's own text, wrapped inside ours, may span several)."""
    return " ".join(str(message).split())


def run(func, args, prog: str) -> int:
    """Call ``func(args)`` and return its exit code (None: 0); bad input becomes one line on stderr
    and exit code 2.

    Warnings print as one line; SIGTERM and Ctrl-C unwind like an error, so no temporary file or
    folder is left behind, and exit with the shell's codes (143, 130).
    """
    def one_line(message, category, filename, lineno, file=None, line=None):
        print(f"{prog}: warning: {_line(message)}", file=file or sys.stderr)

    previous = signal.signal(signal.SIGTERM, _terminate) if _main_thread() else None
    with warnings.catch_warnings():
        warnings.showwarning = one_line
        try:
            code = func(args)
        except CrossmapError as e:
            print(f"{prog}: error: {_line(e)}", file=sys.stderr)
            return 2
        except OSError as e:  # the library names paths itself; this is the safety net
            if isinstance(e, BrokenPipeError):  # output piped into e.g. `head`, which stopped reading
                os.dup2(os.open(os.devnull, os.O_WRONLY), sys.stdout.fileno())
                return 0
            print(f"{prog}: error: {FileAccessError.from_os_error(e.filename or '?', e, 'access')}",
                  file=sys.stderr)
            return 2
        except KeyboardInterrupt as e:  # a batch says what finished and how to continue
            print(f"{prog}: interrupted" + (f": {_line(e)}" if str(e) else ""), file=sys.stderr)
            return 130
        except Terminated:
            print(f"{prog}: terminated", file=sys.stderr)
            return 143
        finally:
            if previous is not None:
                signal.signal(signal.SIGTERM, previous)
    return code or 0


def _main_thread() -> bool:
    import threading

    return threading.current_thread() is threading.main_thread()


def main(argv=None) -> int:
    args = build_parser().parse_args(argv)
    return run(args.func, args, "crossmap")


if __name__ == "__main__":
    raise SystemExit(main())
