"""The realistic face and the movies with sound (issue 17), measured in one run.

1. ``meshes/ict`` storage and loading: the committed folder (float16 deltas in one file) against the
   same rig written as one OBJ per expression, and the float16 error measured against its bound
   (the rig rebuilt from ``../shared/external/ict-facekit`` when it is there).
2. A corpus capture onto the face: the virtual actor's captures of the same sentences (seed 0)
   retargeted onto ``ict`` and onto ``tilly`` by the geometric route (each test take on its own)
   and the trained route (fitted on the training takes): weight RMSE over the controls the truth
   drives, and the correlation of jawOpen, mouthPucker and mouthClose with the truth.
3. Movies: rendering 5 s at 30 fps, 640x480 (the demo's movie) on tilly and on ict, and adding the
   recording's sound to it (what ``animate(audio=)`` does after the frames): seconds, the ratio the
   sound costs, the streams' durations.

    .venv/bin/python benchmarks/see_and_hear.py [--takes 20] [--append]
"""

from __future__ import annotations

import os

for _var in ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ.setdefault(_var, "1")

import argparse  # noqa: E402
import datetime  # noqa: E402
import tempfile  # noqa: E402
import time  # noqa: E402
import warnings  # noqa: E402
from pathlib import Path  # noqa: E402

import numpy as np  # noqa: E402

import crossmap  # noqa: E402
from crossmap.characters import committed_meshes, load_character  # noqa: E402
from crossmap.characters.ictface import ICT_NAME  # noqa: E402
from dam.examples import recorded_sentence  # noqa: E402

ROOT = Path(__file__).resolve().parents[1]
ICT_SOURCE = next((d / "shared" / "external" / "ict-facekit" for d in (ROOT.parent, ROOT.parent.parent)
                   if (d / "shared").is_dir()), ROOT.parent / "shared" / "external" / "ict-facekit")
SPEECH = recorded_sentence()[0]
RESULTS = Path(__file__).with_name("RESULTS.md")
OUT: list[str] = []


def say(line: str = "") -> None:
    print(line, flush=True)
    OUT.append(line)


def folder_bytes(folder: Path) -> int:
    return sum(p.stat().st_size for p in folder.iterdir() if p.is_file())


def best_of(fn, repeat: int = 3) -> float:
    times = []
    for _ in range(repeat):
        t0 = time.perf_counter()
        fn()
        times.append(time.perf_counter() - t0)
    return min(times)


def storage(tmp: Path) -> None:
    from crossmap.io.deltas import float16_error

    folder = committed_meshes() / ICT_NAME
    face = crossmap.load(folder)
    crossmap.save(face, tmp / "obj", deltas="obj")
    compact, objs = folder_bytes(folder), folder_bytes(tmp / "obj")
    t_compact = best_of(lambda: crossmap.load(folder))
    t_obj = best_of(lambda: crossmap.load(tmp / "obj"))
    say("\n### 1. `meshes/ict`: storage and loading\n")
    say("| | bytes | load (best of 3) |")
    say("|---|---|---|")
    say(f"| committed (neutral.obj + deltas.npz float16 + rig.json + preview, licence, README) | {compact:,} | "
        f"{t_compact:.2f} s |")
    say(f"| the same rig as one OBJ per expression (`deltas='obj'`) | {objs:,} | {t_obj:.2f} s |")
    say(f"| ratio | {compact / objs:.3f} | {t_compact / t_obj:.3f} |")
    bound_mm = float(crossmap.validation.convert_units(float16_error(face.B).max(), face.units, "mm"))
    if (ICT_SOURCE / "manifest.json").is_file():
        from crossmap.characters.ictface import build_ict

        exact = build_ict(ICT_SOURCE)
        err = np.abs(exact.B - face.B)
        within = bool((err <= float16_error(exact.B)).all())
        say(f"\nfloat16 deltas against the float64 ones rebuilt from {ICT_SOURCE.name}: largest error "
            f"{float(crossmap.validation.convert_units(err.max(), face.units, 'mm')):.4f} mm, RMS "
            f"{float(crossmap.validation.convert_units(np.sqrt((err ** 2).mean()), face.units, 'mm')):.5f} mm; "
            f"every coordinate within its bound: {within} (largest bound {bound_mm:.4f} mm).")
    else:
        say(f"\n(no {ICT_SOURCE}: the float16 error is not measured; its bound is {bound_mm:.4f} mm)")


def quiet(fn, *args, **kwargs):
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        return fn(*args, **kwargs)


def retarget(n_takes: int) -> None:
    from crossmap.mapper import CrossMapper
    from dam.actor.takes import generate_takes

    actor = load_character("actor")
    say(f"\n### 2. The virtual actor's captures onto the face ({n_takes} takes, seed 0: "
        f"{int(round(0.8 * n_takes))} train, the rest test)\n")
    say("| character | route | weight RMSE (driven controls) | corr jawOpen | corr mouthPucker | corr mouthClose | "
        "controls driven |")
    say("|---|---|---|---|---|---|---|")
    for name in ("tilly", ICT_NAME):
        rig = load_character(name)
        takes = list(generate_takes(n_takes, 0, rig, actor))
        train = [t for t, split in takes if split == "train"]
        test = [t for t, split in takes if split == "test"]
        truth = np.concatenate([t.truth.values for t in test])
        driven = np.flatnonzero(np.ptp(np.concatenate([t.truth.values for t in train + test]), axis=0) > 1e-6)
        trained = quiet(CrossMapper(rig=rig, route="trained").fit, [t.capture for t in train], [t.truth for t in train])
        routes = {"geometric": [quiet(CrossMapper(rig=rig).fit(t.capture).transform, t.capture) for t in test],
                  "trained": [quiet(trained.transform, t.capture) for t in test]}
        for route, curves in routes.items():
            w = np.concatenate([c.select(rig.controls).values for c in curves])
            rmse = float(np.sqrt(np.mean((w[:, driven] - truth[:, driven]) ** 2)))
            corr = [np.corrcoef(w[:, rig.index(c)], truth[:, rig.index(c)])[0, 1]
                    for c in ("jawOpen", "mouthPucker", "mouthClose")]
            say(f"| {name} | {route} | {rmse:.4f} | {corr[0]:.3f} | {corr[1]:.3f} | {corr[2]:.3f} | "
                f"{len(driven)} of {rig.n_controls} |")


def movies(tmp: Path) -> None:
    from crossmap.io.arkit import transfer
    from crossmap.viz.soundtrack import movie_streams, mux_audio, read_recording
    from crossmap.viz import animate

    say("\n### 3. Movies: 5 s at 30 fps, 640x480; the sound muxed into the rendered movie\n")
    say("| character | render (silent) | adding the sound (`mux_audio`) | ratio | video / audio stream (s) |")
    say("|---|---|---|---|---|")
    t = np.arange(0, 5.0, 1 / 30)
    speech = crossmap.Curves(np.column_stack([0.4 + 0.4 * np.sin(2 * np.pi * 2.1 * t) ** 2,
                                              0.3 * (1 + np.sin(2 * np.pi * 0.7 * t))]),
                             ["jawOpen", "mouthPucker"], 30.0)
    recording = read_recording(SPEECH)
    for name in ("tilly", ICT_NAME):
        rig = load_character(name)
        silent = tmp / f"{name}.mp4"
        render = best_of(lambda: animate(rig, transfer(speech, rig.controls), silent), repeat=1)
        mux = best_of(lambda: mux_audio(str(silent), recording, 0.0, 5.0, str(tmp / f"{name}_voice.mp4")))
        video, audio = movie_streams(tmp / f"{name}_voice.mp4")
        say(f"| {name} | {render:.1f} s | {mux:.2f} s (best of 3) | {mux / render:.3f} | "
            f"{video.duration:.4f} / {audio.duration:.4f} |")


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    p.add_argument("--takes", type=int, default=20)
    p.add_argument("--append", action="store_true", help="append the tables to benchmarks/RESULTS.md")
    args = p.parse_args()
    load = os.getloadavg()[0]
    say(f"\n## The realistic face and movies with sound — `benchmarks/see_and_hear.py` ({datetime.date.today()})\n")
    say(f"`.venv/bin/python benchmarks/see_and_hear.py --takes {args.takes}` (BLAS on one thread); load average "
        f"{load:.1f} on the 2 shared cores at the start: the times are wall seconds under that load, the ratios "
        "are what to read.")
    with tempfile.TemporaryDirectory() as tmp:
        storage(Path(tmp))
        retarget(args.takes)
        movies(Path(tmp))
    if args.append:
        with open(RESULTS, "a", encoding="utf-8") as f:
            f.write("\n".join(OUT) + "\n")


if __name__ == "__main__":
    main()
