"""``dam live``: lip-sync curves from speech as it is spoken, to a file, OSC, Live Link and a page.

Examples::

    dam live tilly.dam.npz --audio line.wav --transcript line.txt --realtime --out line.csv --json
    dam live tilly.dam.npz --mic --osc 127.0.0.1:9000 --out session.csv       # Ctrl-C ends it
    dam live tilly.dam.npz --audio line.wav --realtime --serve 8000 --out line.csv   # open the page first
    dam live tilly.dam.npz --audio line.wav --livelink 127.0.0.1:11111 --out line.csv   # to Unreal
"""

from __future__ import annotations

import json
import sys

__all__ = ["add_live_parser"]


def add_live_parser(sub) -> None:
    """Register ``dam live`` on the ``dam`` command's subparsers."""
    p = sub.add_parser("live", help="lip-sync from speech as it arrives (file at real-time pace, or microphone)",
                       description=__doc__.split("\n\n")[0])
    p.add_argument("model", help="DAM model file (dam train)")
    speech = p.add_mutually_exclusive_group(required=True)
    speech.add_argument("--audio", metavar="FILE", help="recorded speech, fed in 20 ms chunks (WAV, FLAC, OGG)")
    speech.add_argument("--mic", action="store_true", help="the default microphone (sounddevice); Ctrl-C ends")
    p.add_argument("--realtime", action="store_true",
                   help="with --audio: feed the file at the pace it was spoken, as a microphone would")
    p.add_argument("--transcript", metavar="FILE", help="what is said (UTF-8 text): recognition follows it; "
                                                        "without one, phones are recognized freely")
    p.add_argument("--lexicon", metavar="FILE", help="user pronunciations, CMUdict format")
    p.add_argument("--lookahead", type=float, metavar="MS",
                   help="most milliseconds a frame waits for the audio after its time (default 150)")
    p.add_argument("--fps", type=float, help="frame rate of the curves (default: the model's training rate)")
    p.add_argument("--rig", help="character (name or path): clips to its ranges; the page shows it "
                                 "(default with --serve: the first committed character with the model's controls)")
    p.add_argument("--osc", metavar="HOST:PORT", help="send one OSC bundle per frame, one address per ARKit shape")
    p.add_argument("--livelink", metavar="HOST:PORT", help="send Live Link Face packets (Unreal listens on 11111)")
    p.add_argument("--serve", type=int, metavar="PORT",
                   help="serve the live page on 127.0.0.1:PORT and wait for it to connect before starting")
    p.add_argument("--out", required=True, help="curves written when the stream ends (.csv .npz .anim .json .glb)")
    p.add_argument("--json", action="store_true", help="print latency statistics and the real-time factor as JSON")
    p.set_defaults(func=_cmd_live)


def _serve_rig(controls, rig):
    """The rig the page shows: ``rig``, else the first committed character with every control."""
    from crossmap.characters import CHARACTERS, load_character

    from dam.errors import DamError

    if rig is not None:
        return rig
    for name in CHARACTERS:
        candidate = load_character(name)
        if all(c in candidate.controls for c in controls):
            return candidate
    raise DamError("--serve: no committed character has the model's controls; give the character with --rig")


def _cmd_live(args) -> None:
    from crossmap.characters import load_character
    from crossmap.cli_options import check_out_folder
    from crossmap.io import curves_options

    from dam.errors import DamError
    from dam.live.outputs import CurvesRecorder, LiveLinkSender, OscSender, parse_address
    from dam.live.phones import RecognizedPhones
    from dam.live.session import file_chunks, mic_chunks, stream_audio
    from dam.live.synth import DEFAULT_LOOKAHEAD
    from dam.model.file import load_model
    from dam.speech.aligner import read_transcript

    if args.realtime and args.audio is None:
        raise DamError("--realtime goes with --audio (a microphone is real time already)")
    if args.lookahead is not None and not args.lookahead >= 0:
        raise DamError(f"--lookahead must be >= 0 ms, got {args.lookahead:g}")
    osc = parse_address(args.osc, "--osc") if args.osc else None
    livelink = parse_address(args.livelink, "--livelink") if args.livelink else None
    rig = None if args.rig is None else load_character(args.rig)
    options = curves_options(args.out, rig=rig)
    check_out_folder(args.out)
    model = load_model(args.model)
    if not hasattr(model, "model_"):
        raise DamError(f"{args.model}: dam live synthesizes with a DAM, this file holds a {type(model).__name__}")
    controls = list(model.controls_)
    text = read_transcript(args.transcript) if args.transcript else None
    chunks = file_chunks(args.audio) if args.audio else mic_chunks()
    recognizer = RecognizedPhones(text, lexicon=args.lexicon)
    fps = model.model_.fps if args.fps is None else args.fps
    recorder = CurvesRecorder(controls, fps, args.out, **options)
    outputs = [recorder]
    server = None
    try:
        if osc:
            outputs.append(OscSender(controls, *osc))
        if livelink:
            outputs.append(LiveLinkSender(controls, fps, *livelink))
        if args.serve is not None:
            from dam.live.server import LiveServer

            server = LiveServer(controls, fps, rig=_serve_rig(controls, rig), port=args.serve).start()
            outputs.append(server)
            print(f"open {server.url} (waiting for it to connect)", file=sys.stderr, flush=True)
            server.wait_for_client()
        lookahead = DEFAULT_LOOKAHEAD if args.lookahead is None else args.lookahead / 1000.0
        report = stream_audio(model, chunks, recognizer=recognizer, lookahead=lookahead, fps=fps, rig=rig,
                              outputs=outputs, realtime=args.realtime or args.mic)
    finally:
        for out in outputs[1:]:
            out.close()
    summary = {"out": str(args.out), "source": "transcript" if text else "recognized", **report.summary()}
    if args.json:
        print(json.dumps(summary))
    else:
        lat = summary["latency_ms"]
        print(f"streamed {summary['n_frames']} frames at {fps:g} fps over {summary['duration_s']:.2f} s; latency "
              f"({summary['latency_clock']}) p50 {lat['p50']} ms, p95 {lat['p95']} ms, max {lat['max']} ms; "
              f"real-time factor {summary['real_time_factor']:.3f} -> {args.out}")
