"""Video-tracker landmarks against ground truth, in one run: prior or not, beside the marker route.

1. Synthetic tracks (``dam.actor.landmarks``): the test takes of the default corpus (seed 0, the
   last 20 of 100) at 25 fps, MediaPipe's 478 landmarks on the filmed face projected through a
   pinhole camera 50 cm away with head motion, tracker jitter and lost frames, written as
   MediaPipe ``.npz`` and read back; retargeted onto the default character (tilly) with the
   defaults. Actor = character: tilly's own face filmed; actor != character: the actor's face
   (its own weights, the character's truth curves). Beside: the marker route on the 40 sites at
   the same noise per coordinate, OpenFace CSV tracks, and the statistics of the issue
   (controls above 0.15, antagonistic pairs both above 0.4, lip aperture and width correlation).
2. What the orthographic reading costs: noise-free tracks of the same takes through cameras at
   30 to 500 cm, the landmark geometry's error after the best similarity, and the weight error.
0. The virtual actor's own truth curves: how often smile and pucker are both above 0.4, and in
   which phones.
3. MediaPipe on rendered takes: the actor's face rendered with pyvista (head motion, 25 fps),
   tracked by MediaPipe itself (``make mediapipe``), retargeted onto ``meshes/actor`` with the
   defaults as ``crossmap retarget CLIP.npz --rig meshes/actor`` does, and onto tilly.
4. The prior's shape, per setting in one table: on section 3's MediaPipe tracks (``--cache`` of a
   section-3 run) the lip aperture and width correlation with MediaPipe's (pooled over the takes
   and the mean per take), and on section 1's synthetic tracks the weight RMSE, both for actor =
   character and actor != character.

    .venv/bin/python benchmarks/trackers.py [--takes 20] [--rendered 4]
"""

from __future__ import annotations

import os

for _var in ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ.setdefault(_var, "1")

import argparse  # noqa: E402
import atexit  # noqa: E402
import shutil  # noqa: E402
import sys  # noqa: E402
import tempfile  # noqa: E402
import warnings  # noqa: E402
from pathlib import Path  # noqa: E402

import numpy as np  # noqa: E402

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "tools"))

import crossmap  # noqa: E402
from crossmap.characters import load_character  # noqa: E402
from crossmap.examples import record  # noqa: E402
from crossmap.io.mediapipe import write_landmarks_npz  # noqa: E402
from crossmap.mapper import CrossMapper  # noqa: E402
from crossmap.markers.trackers import rest_frame  # noqa: E402
from crossmap.solve.prior import fit_prior  # noqa: E402
from dam.actor.landmarks import Camera, Jitter, film, ibug_from_mediapipe, landmark_points, to_mediapipe, to_openface  # noqa: E402

PAIRS = [("jawOpen", "mouthClose"), ("jawOpen", "mouthPress"), ("mouthSmile_L", "mouthPucker"),
         ("mouthSmile_R", "mouthPucker"), ("mouthFunnel", "mouthPress"), ("mouthUpperUp", "mouthPress"),
         ("mouthLowerDown", "mouthPress"), ("mouthStretch_L", "mouthPucker"), ("mouthStretch_R", "mouthPucker")]
TMP = Path(tempfile.mkdtemp())
atexit.register(shutil.rmtree, TMP, ignore_errors=True)
#: section 3's solves: the default, the prior weaker, none, and antagonists alone
SOLVES = [("default (prior)", {}), ("prior weight 0.1", {"prior_weight": 0.1}),
          ("prior weight 0.3", {"prior_weight": 0.3}), ("no prior", {"prior": "off"}),
          ("no prior, antagonists 1", {"prior": "off", "antagonists": 1.0})]


def quiet(fn, *args, **kwargs):
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        return fn(*args, **kwargs)


def stats(W, names):
    """Mean controls above 0.15, and the fraction of frames with an antagonistic pair above 0.4."""
    ix = {n: i for i, n in enumerate(names)}
    both = np.zeros(len(W), bool)
    for a, b in PAIRS:
        if a in ix and b in ix:
            both |= (W[:, ix[a]] > 0.4) & (W[:, ix[b]] > 0.4)
    return float((W > 0.15).sum(axis=1).mean()), float(both.mean())


def mouth(rig, W):
    """(n,) lip aperture (mean over the paired inner-lip vertices) and mouth width of ``rig`` at ``W``."""
    up, lo, corners = rig.region("lips_upper"), rig.region("lips_lower"), rig.region("mouth_corners")[:2]
    idx = np.concatenate([up, lo, corners])
    V = rig.V[idx] + np.tensordot(W, rig.B[:, idx], axes=(1, 0))
    n = len(up)
    return np.linalg.norm(V[:, :n] - V[:, n:2 * n], axis=2).mean(axis=1), np.linalg.norm(V[:, -2] - V[:, -1], axis=1)


def corr(a, b):
    ok = np.isfinite(a) & np.isfinite(b)
    return float(np.corrcoef(a[ok], b[ok])[0, 1])


def mediapipe_file(points_cm, rng, camera=Camera(), jitter=Jitter(), name="clip"):
    uvz, centre = film(points_cm, 25.0, rng, camera=camera, jitter=jitter)
    path = TMP / f"{name}.npz"
    with open(path, "wb") as f:
        write_landmarks_npz(f, to_mediapipe(uvz, centre, camera), 25.0, camera.size)
    return crossmap.load(path)


def noise_mm(camera=Camera(), jitter=Jitter()):
    """The tracker jitter's RMS per coordinate in mm at the face (image axes and depth)."""
    from dam.actor.landmarks import DEPTH_NOISE

    px = np.hypot(jitter.white_px, jitter.drift_px)
    mm_per_px = 10 * camera.distance / camera.focal
    return float(np.sqrt((2 * px ** 2 + (DEPTH_NOISE * px) ** 2) / 3) * mm_per_px)


def section0(tilly, takes):
    """The virtual actor's own curves: which phones drive smile and pucker above 0.4 together."""
    from collections import Counter

    from dam.actor.articulation import PHONE_TARGETS, _A

    ix = {n: i for i, n in enumerate(tilly.controls)}
    share, frames, n_both, n = Counter(), Counter(), 0, 0
    for take in takes:
        W, t = take.truth.values, take.truth.times
        both = (W[:, ix["mouthSmile_L"]] > 0.4) & (W[:, ix["mouthPucker"]] > 0.4)
        n_both, n = n_both + int(both.sum()), n + len(W)
        for p in take.alignment.phones:
            inside = (t >= p.start) & (t < p.end)
            share[p.label] += int(both[inside].sum())
            frames[p.label] += int(inside.sum())
    print(f"\n### 0. The virtual actor's truth: mouthSmile_L and mouthPucker both above 0.4 in {n_both / n:.1%} of "
          f"{n} frames ({len(takes)} takes, 25 fps)\n")
    print("| phone | share of those frames | of the phone's frames | round target, strength | spread target, strength |")
    print("|---|---|---|---|---|")
    for phone, c in share.most_common(10):
        tau, st = PHONE_TARGETS[phone][0]
        print(f"| {phone} | {c / n_both:.1%} | {c / frames[phone]:.0%} | {tau[_A['round']]:g}, {st[_A['round']]:g} | "
              f"{tau[_A['spread']]:g}, {st[_A['spread']]:g} |")


def section1(tilly, actor, takes, train, only_noisy=False):
    sigma = noise_mm()
    print(f"\n### 1. Synthetic tracks ({len(takes)} test takes, 25 fps, camera at 50 cm, head motion up to 8 deg and "
          f"2 cm, jitter {Jitter().white_px} px white + {Jitter().drift_px} px drifting (depth x1.5), {Jitter().lost:.0%} "
          f"of frames lost in runs; = {sigma:.2f} mm per coordinate at the face)\n")
    user = fit_prior([t.truth for t in train[:10]], source="10 training takes")
    truth = np.concatenate([t.truth.values for t in takes])
    n_truth, pair_truth = stats(truth, tilly.controls)
    print("| tracks | solve | weight RMSE | vs no prior | controls > 0.15 (truth "
          f"{n_truth:.2f}) | antagonistic pair > 0.4 (truth {pair_truth:.1%}) | aperture corr | width corr |")
    print("|---|---|---|---|---|---|---|---|")
    noisy = Jitter(white_px=0.8, drift_px=0.8)
    cases = [("actor = character", tilly, "tilly", Jitter()), ("actor != character", actor, "actor", Jitter()),
             ("actor != character, jitter x2", actor, "actor", noisy)]
    for face, rig_src, who, jitter in cases[2:] if only_noisy else cases:
        caps, markers = [], []
        for i, take in enumerate(takes):
            w = take.truth.values if who == "tilly" else take.actor.values
            caps.append(mediapipe_file(landmark_points(rig_src, who, w), np.random.default_rng(1000 + i), jitter=jitter))
            X = rig_src.site_positions(w)
            markers.append(record(X, rig_src.sites.labels, 25.0, np.random.default_rng(2000 + i),
                                  noise_mm=noise_mm(jitter=jitter), missing=0.0)[0])
        variants = [("markers (40 sites), same noise", markers, dict(prior="off")),
                    ("markers (40 sites), same noise, default prior", markers, dict(prior="on")),
                    ("MediaPipe, no prior", caps, dict(prior="off")),
                    ("MediaPipe, no prior, l2 = 0.01", caps, dict(prior="off", l2=0.01)),
                    ("MediaPipe, default prior", caps, dict()),
                    ("MediaPipe, prior weight 3", caps, dict(prior_weight=3.0)),
                    ("MediaPipe, prior of 10 training takes", caps, dict(prior=user)),
                    ("MediaPipe, default prior + antagonists 1", caps, dict(antagonists=1.0)),
                    ("MediaPipe, no prior, antagonists 1", caps, dict(prior="off", antagonists=1.0))]
        if jitter is noisy:   # the noisy tracks: the route and the default only
            variants = [v for v in variants if v[0] in ("markers (40 sites), same noise", "MediaPipe, no prior",
                                                        "MediaPipe, default prior")]
        base = None
        for name, data, kw in variants:
            try:
                W = [quiet(lambda c: CrossMapper(rig=tilly, **kw).fit(c).transform(c), c).values for c in data]
            except crossmap.errors.CaptureError as e:   # a failure is a result too
                print(f"| {face} | {name} | fails: {e} | | | | | |", flush=True)
                continue
            Wc = np.concatenate(W)
            e = float(np.sqrt(((Wc - truth) ** 2).mean()))
            if name == "MediaPipe, no prior":
                base = e
            n_on, pair = stats(Wc, tilly.controls)
            a_fit, w_fit = mouth(tilly, Wc)
            a_true, w_true = mouth(tilly, truth)
            rel = f"{1 - e / base:.0%} below" if base and name.startswith("MediaPipe") and name != "MediaPipe, no prior" else ""
            print(f"| {face} | {name} | {e:.4f} | {rel} | {n_on:.2f} | {pair:.1%} | {corr(a_fit, a_true):.3f} | "
                  f"{corr(w_fit, w_true):.3f} |", flush=True)
        if who == "actor" and jitter is not noisy:
            ib = ibug_from_mediapipe()
            for kw, name in ((dict(prior="off"), "OpenFace CSV, no prior"), (dict(), "OpenFace CSV, default prior")):
                W = []
                for i, take in enumerate(takes):
                    uvz, _ = film(landmark_points(actor, "actor", take.actor.values)[:, ib], 25.0,
                                  np.random.default_rng(1000 + i))
                    crossmap.save(to_openface(uvz, 25.0), TMP / "of.csv", format="openface")
                    cap = crossmap.load(TMP / "of.csv")
                    W.append(quiet(lambda c: CrossMapper(rig=tilly, **kw).fit(c).transform(c), cap).values)
                Wc = np.concatenate(W)
                n_on, pair = stats(Wc, tilly.controls)
                print(f"| {face} | {name} | {np.sqrt(((Wc - truth) ** 2).mean()):.4f} | | {n_on:.2f} | {pair:.1%} | "
                      f"| |", flush=True)


def section2(tilly, takes):
    from crossmap.maths.rigid import similarity_transform

    print("\n### 2. The orthographic reading's cost (noise-free, actor = character, no prior)\n")
    print("| camera distance | head | landmark geometry error after similarity (mm RMS) | weight RMSE |")
    print("|---|---|---|---|")
    for distance in (30.0, 50.0, 100.0, 500.0):
        for moving in (False, True):
            cam = Camera(distance=distance, fov=40.0 * 50.0 / distance)   # the face the same size in the image
            jit = Jitter(0.0, 0.0, 0.0, (2, 8), 8.0 if moving else 0.0, 2.0 if moving else 0.0)
            geo, err, n = 0.0, 0.0, 0
            for i, take in enumerate(takes[:8]):
                P = landmark_points(tilly, "tilly", take.truth.values)
                cap = mediapipe_file(P, np.random.default_rng(i), cam, jit)
                f = 0
                sim = similarity_transform(cap.points[f], P[f])
                geo += float(((sim.apply(cap.points[f]) - P[f]) ** 2).sum(axis=1).mean())
                W = quiet(lambda c: CrossMapper(rig=tilly, prior="off").fit(c).transform(c), cap).values
                err += float(((W - take.truth.values) ** 2).sum())
                n += W.size
            print(f"| {distance:g} cm | {'moving' if moving else 'still'} | {10 * np.sqrt(geo / 8):.2f} | "
                  f"{np.sqrt(err / n):.4f} |", flush=True)


def section3(tilly, actor, takes, cache=None):
    from scipy.spatial.transform import Rotation

    from dam.actor.takes import _smooth_motion
    from face_camera import face_camera, plotter, render, run_mediapipe

    print(f"\n### 3. MediaPipe Face Mesh on rendered takes ({len(takes)} test takes, the actor's face, 25 fps, 640x640, "
          "head turns up to 8 deg)\n")
    camera = face_camera(actor, distance=45.0)
    cache = Path(cache) if cache else TMP
    cache.mkdir(parents=True, exist_ok=True)
    p, mesh = plotter(actor, camera)
    centre = np.asarray(camera.centre) - [0.0, 0.0, 6.0]
    rows = {"actor": [], "tilly": []}
    measured_a, measured_w, lost = [], [], 0
    for i, take in enumerate(takes):
        buf = cache / f"rendered{i}.npz"
        if not buf.exists():   # MediaPipe's output on the renders, kept for --cache runs
            rng = np.random.default_rng(3000 + i)
            w = take.actor.values
            angles = _smooth_motion(len(w), 25.0, 8.0, rng) * [1.0, 0.6, 0.4]
            images = []
            for t in range(len(w)):
                R = Rotation.from_euler("YXZ", angles[t], degrees=True).as_matrix()
                images.append(render(p, mesh, (actor.evaluate(w[t]) - centre) @ R.T + centre)[0])
            with open(buf, "wb") as f:
                write_landmarks_npz(f, run_mediapipe(images), 25.0, camera.size)
        cap = crossmap.load(buf)
        lost += int(np.isnan(cap.points[:, 0, 0]).sum())
        a = np.linalg.norm(cap.points[:, 13] - cap.points[:, 14], axis=1)
        wd = np.linalg.norm(cap.points[:, 78] - cap.points[:, 308], axis=1)
        measured_a.append(a)
        measured_w.append(wd)
        for name, rig, truth in (("actor", actor, take.actor.values), ("tilly", tilly, take.truth.values)):
            for label, kw in SOLVES:
                W = quiet(lambda c: CrossMapper(rig=rig, **kw).fit(c).transform(c), cap).values
                rows[name].append((label, W, truth))
    p.close()
    a, wd = np.concatenate(measured_a), np.concatenate(measured_w)
    n_frames = len(a)
    a_true, w_true = mouth(actor, np.concatenate([t.actor.values for t in takes]))
    print(f"MediaPipe lost the face in {lost} of {n_frames} frames. Its own aperture (mp13-mp14) correlates "
          f"{corr(a, a_true):.3f} and its width (mp78-mp308) {corr(wd, w_true):.3f} with the rendered face's.\n")
    print("| character | solve | weight RMSE vs truth | controls > 0.15 | antagonistic pair > 0.4 | aperture corr "
          "(mp13-mp14) | width corr (mp78-mp308) | truth: controls > 0.15, pairs |")
    print("|---|---|---|---|---|---|---|---|")
    for name, rig in (("actor", actor), ("tilly", tilly)):
        for label, _ in SOLVES:
            sel = [(W, T) for pr, W, T in rows[name] if pr == label]
            W, T = np.concatenate([x for x, _ in sel]), np.concatenate([y for _, y in sel])
            n_on, pair = stats(W, rig.controls)
            t_on, t_pair = stats(T, rig.controls)
            ap, width = mouth(rig, W)
            print(f"| {name} | {label} | {np.sqrt(((W - T) ** 2).mean()):.4f} | {n_on:.2f} | {pair:.1%} | "
                  f"{corr(ap, a):.3f} | {corr(width, wd):.3f} | {t_on:.2f}, {t_pair:.1%} |", flush=True)


#: section 4's settings: none, the plain MAP prior (the default before), the default, weaker ones
MOTION = [("no prior", {"prior": "off"}),
          ("prior along every direction (MAP), mouth weight 3", {"prior_relative": None}),
          ("default: prior where the data see less than it (relative 1), mouth weight 3", {}),
          ("the same without the mouth's weight (mouth_weight 0: the default before)", {"mouth_weight": 0.0}),
          ("mouth weight 1", {"mouth_weight": 1.0}), ("mouth weight 10", {"mouth_weight": 10.0}),
          ("prior where the data see less than 0.3 times it", {"prior_relative": 0.3}),
          ("prior where the data see less than 3 times it", {"prior_relative": 3.0}),
          ("default + antagonists 1", {"antagonists": 1.0}),
          ("prior weight 0.3, every direction", {"prior_weight": 0.3, "prior_relative": None}),
          ("prior weight 0.1, every direction", {"prior_weight": 0.1, "prior_relative": None}),
          ("prior weight 0.1, every direction, antagonists 1", {"prior_weight": 0.1, "prior_relative": None,
                                                                "antagonists": 1.0})]


def section4(tilly, actor, takes, cache):
    """Motion against plausibility per solve setting: section 3's MediaPipe tracks and section 1's synthetic ones."""
    rendered = sorted(Path(cache).glob("rendered*.npz"), key=lambda f: int(f.stem[8:]))
    caps = [crossmap.load(f) for f in rendered]
    synthetic = {who: [mediapipe_file(landmark_points(rig, who, (t.truth if who == "tilly" else t.actor).values),
                                      np.random.default_rng(1000 + i), name=f"{who}{i}") for i, t in enumerate(takes)]
                 for who, rig in (("actor", actor), ("tilly", tilly))}
    truth = np.concatenate([t.truth.values for t in takes])
    rests = []
    for c, t in zip(caps, takes):   # the frame displacements are measured from, and the truth there
        f = rest_frame(c)
        k = int(np.argmax(t.actor.values[f]))
        rests.append(f"{f} ({actor.controls[k]} {t.actor.values[f, k]:.2f})")
    print(f"\n### 4. The prior's shape ({len(caps)} MediaPipe-tracked rendered takes retargeted onto the actor; "
          f"{len(takes)} synthetic takes onto tilly)\n")
    print(f"Rest frames of the rendered takes (the truth's largest weight there): {'; '.join(rests)}\n")
    rendered_truth = mouth(actor, np.concatenate([t.actor.values for t in takes[:len(caps)]]))
    print("| solve | aperture corr, pooled / per take | width corr, pooled / per take | aperture, width corr with "
          "the rendered face's | antagonistic pair > 0.4 | controls > 0.15 | synthetic RMSE, actor != character (vs "
          "no prior) | pairs, controls | synthetic RMSE, actor = character (vs no prior) |")
    print("|---|---|---|---|---|---|---|---|---|")
    base = {}
    for label, kw in MOTION:
        solve = lambda c, rig: quiet(lambda: CrossMapper(rig=rig, **kw).fit(c).transform(c)).values  # noqa: E731
        W = [solve(c, actor) for c in caps]
        ap, wd = zip(*(mouth(actor, w) for w in W))
        mp = [np.linalg.norm(c.points[:, 13] - c.points[:, 14], axis=1) for c in caps]
        mw = [np.linalg.norm(c.points[:, 78] - c.points[:, 308], axis=1) for c in caps]
        n_on, pair = stats(np.concatenate(W), actor.controls)
        cells = [f"{corr(np.concatenate(x), np.concatenate(y)):.3f} / {np.mean([corr(a, b) for a, b in zip(x, y)]):.3f}"
                 for x, y in ((ap, mp), (wd, mw))]
        cells += [f"{corr(np.concatenate(x), y):.3f}" for x, y in zip((ap, wd), rendered_truth)]
        syn = {}
        for who in ("actor", "tilly"):
            Wc = np.concatenate([solve(c, tilly) for c in synthetic[who]])
            syn[who] = (float(np.sqrt(((Wc - truth) ** 2).mean())), *stats(Wc, tilly.controls))
            base.setdefault(who, syn[who][0])
        rel = {who: f"{syn[who][0]:.4f} ({1 - syn[who][0] / base[who]:.0%} below)" if label != "no prior"
               else f"{syn[who][0]:.4f}" for who in syn}
        print(f"| {label} | {cells[0]} | {cells[1]} | {cells[2]}, {cells[3]} | {pair:.1%} | {n_on:.2f} | {rel['actor']} | "
              f"{syn['actor'][2]:.1%}, {syn['actor'][1]:.2f} | {rel['tilly']} |", flush=True)


def main():
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--takes", type=int, default=20)
    ap.add_argument("--rendered", type=int, default=4)
    ap.add_argument("--skip", nargs="*", default=[], help="sections to skip (0 1 2 3 4)")
    ap.add_argument("--only-noisy", action="store_true", help="section 1: only the noisier tracks")
    ap.add_argument("--cache", help="section 3: a folder keeping MediaPipe's tracks of the renders between runs")
    args = ap.parse_args()
    from dam.actor.takes import generate_takes

    actor, tilly = load_character("actor"), load_character("tilly")
    everything = quiet(lambda: [(t, s) for t, s in generate_takes(100, 0, tilly, actor, fps=25.0)])
    train = [t for t, s in everything if s == "train"]
    test = [t for t, s in everything if s == "test"][:args.takes]
    if "0" not in args.skip:
        section0(tilly, [t for t, _ in everything])
    if "1" not in args.skip:
        section1(tilly, actor, test, train, args.only_noisy)
    if "2" not in args.skip:
        section2(tilly, test)
    if "3" not in args.skip:
        section3(tilly, actor, test[:args.rendered], args.cache)
    if "4" not in args.skip and args.cache:
        section4(tilly, actor, test, args.cache)


if __name__ == "__main__":
    main()
