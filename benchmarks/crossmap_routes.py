"""Cross-mapping accuracy: the three routes of ``CrossMapper`` against ground truth, in one run.

1. Actor = character: the test takes of the default corpus (seed 0, 100 takes, the last 20)
   rendered from the character's (``tilly``) own marker sites with head motion, noise and 10% of
   marker-frames missing in dropout runs. The oracle is per-frame bounded least squares at the
   true head pose and correspondence; against it, ``CrossMapper`` per frame (``smooth=0``) and in
   its default mode (whole take, smoothing chosen by GCV), with jitter (mean squared second
   difference) and the marker residual against the injected noise.
2. Actor != character: the default corpus itself (the actor's markers, the character's curves,
   0.2 mm noise): key-face (the corpus' keys), trained (fit on the 80 training takes) and
   geometric routes, and variants, on the same 20 test takes: weight RMSE and the lips-region
   vertex RMSE on the character in mm, beside the actor = character oracle at the same noise.
   Also the literal "regression from displacements to controls" (RidgeCV, grouped CV, clipped
   to the ranges) on the frames where every marker is seen, to compare with the trained route.
3. Dense tracks: the ICT-FaceKit rig driven on its 27 jaw and mouth shapes, the lower face's
   vertices plus the rig's head-rigid region as ``v<index>`` tracks (0.2 mm noise, 10% missing); and the
   same tracks resampled onto another topology (random points on the tracked surface), through
   the closest-point route.

    .venv/bin/python benchmarks/crossmap_routes.py [--takes 100] [--append]
"""

from __future__ import annotations

import os

for _var in ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ.setdefault(_var, "1")

import argparse  # noqa: E402
import datetime  # noqa: E402
import json  # noqa: E402
import sys  # noqa: E402
import time  # noqa: E402
import warnings  # noqa: E402
from pathlib import Path  # noqa: E402

import numpy as np  # noqa: E402

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "tests"))

import crossmap  # noqa: E402
from crossmap import solve as S  # noqa: E402
from crossmap.characters import load_character  # noqa: E402
from crossmap.mapper.estimator import CrossMapper  # noqa: E402

from crossmap.examples import drive_curves, record  # noqa: E402

ICT = next((d / "shared" / "external" / "ict-facekit" for d in (ROOT.parent, ROOT.parent.parent)
            if (d / "shared").is_dir()), ROOT.parent / "shared" / "external" / "ict-facekit")
RESULTS = Path(__file__).with_name("RESULTS.md")
OUT: list[str] = []


def say(line: str = "") -> None:
    print(line, flush=True)
    OUT.append(line)


def quiet(fn, *args, **kwargs):
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        return fn(*args, **kwargs)


def jitter(w):
    return float(np.mean((w[2:] - 2 * w[1:-1] + w[:-2]) ** 2))


def pooled_rmse(pairs):
    """RMSE over all frames of all takes: ``pairs`` of (estimate, truth)."""
    sq = sum(float(((a - b) ** 2).sum()) for a, b in pairs)
    return np.sqrt(sq / sum(a.size for a, _ in pairs))


def lips_rmse_mm(rig, pairs):
    idx = np.concatenate([rig.region("lips_upper"), rig.region("lips_lower")])
    sq, n = 0.0, 0
    for w, truth in pairs:
        d = np.tensordot(w - truth, rig.B[:, idx], axes=(1, 0))   # (frames, verts, 3)
        sq += float((d ** 2).sum(axis=-1).sum())
        n += d.shape[0] * d.shape[1]
    return float(crossmap.validation.convert_units(np.sqrt(sq / n), rig.units, "mm"))


def residual_mm(results):
    r = np.concatenate([res.residuals[res.visible] for res in results])
    return float(crossmap.validation.convert_units(np.sqrt(np.mean(r ** 2)), results[0].units, "mm"))


# -- 1. actor = character ------------------------------------------------------------------------
def actor_is_character(tilly, tests):
    A = tilly.site_basis().transpose(1, 2, 0).reshape(-1, tilly.n_controls)
    data = S.precompute(A, tilly.ranges[:, 0], tilly.ranges[:, 1])
    say("\n### 1. Actor = character (tilly's own 40 sites; the 20 test takes; 10% missing in runs)\n")
    say("| noise | oracle RMSE | per frame | per frame / oracle | default | default vs oracle | jitter default / per frame | "
        "marker residual RMS / injected noise (3-D) | GCV smooth (median) |")
    say("|---|---|---|---|---|---|---|---|---|")
    oracle_default = {}
    for noise in (0.0, 0.1, 0.2):
        o, f, d, jf, jd, smooth, res_f, res_d = [], [], [], [], [], [], [], []
        for i, take in enumerate(tests):
            W = take.truth.values
            cap, (R, t) = record(tilly.site_positions(W), tilly.sites.labels, 60.0, np.random.default_rng(100 + i),
                                 noise_mm=noise, missing=0.1)
            truth_frame = np.einsum("nji,nmj->nmi", R, cap.points - t[:, None]) / 10.0
            o.append((quiet(S.solve_frames, data, (truth_frame - tilly.site_neutral()).reshape(len(W), -1)).w, W))
            per_frame = quiet(CrossMapper(rig=tilly, smooth=0).fit(cap).retarget, cap)
            default = quiet(CrossMapper(rig=tilly).fit(cap).retarget, cap)
            f.append((per_frame.curves.values, W))
            d.append((default.curves.values, W))
            jf.append(jitter(per_frame.curves.values))
            jd.append(jitter(default.curves.values))
            smooth.append(default.smooth)
            res_f.append(per_frame)
            res_d.append(default)
        eo, ef, ed = pooled_rmse(o), pooled_rmse(f), pooled_rmse(d)
        oracle_default[noise] = ed
        injected = noise * np.sqrt(3)
        ratio = lambda a: f"{a / eo:.3f}x" if noise else "-"
        below = f"{1 - ed / eo:.0%} below" if noise else "-"
        resid = (f"{residual_mm(res_f):.3f} / {injected:.3f} mm = {residual_mm(res_f) / injected:.2f} (per frame), "
                 f"{residual_mm(res_d) / injected:.2f} (default)") if noise else f"{residual_mm(res_d):.1e} mm"
        say(f"| {noise} mm | {eo:.4f} | {ef:.4f} | {ratio(ef)} | {ed:.4f} | {below} | "
            f"{np.sum(jd) / np.sum(jf):.3f} | {resid} | {np.median(smooth):.3g} |")
    return oracle_default


# -- 2. actor != character -----------------------------------------------------------------------
def inverse_regression(train_results, train_truth, test_results, test_truth, solved, lo, hi):
    """RidgeCV from stabilized displacements (frames with every marker seen) to controls."""
    from sklearn.linear_model import RidgeCV
    from sklearn.model_selection import GroupKFold

    def rows(results, truths):
        X, Y, g = [], [], []
        for i, (res, w) in enumerate(zip(results, truths)):
            ok = res.visible.all(axis=1)
            X.append(res.targets[ok].reshape(int(ok.sum()), -1))
            Y.append(w[ok][:, solved])
            g.append(np.full(int(ok.sum()), i))
        return np.concatenate(X), np.concatenate(Y), np.concatenate(g)

    X, Y, g = rows(train_results, train_truth)
    keep = np.arange(0, len(X), max(1, len(X) // 6000))
    scale = float(np.trace(np.cov(X[keep].T)))
    model = RidgeCV(alphas=scale * np.logspace(-8, 0, 17), cv=list(GroupKFold(5).split(X[keep], groups=g[keep])),
                    scoring="neg_mean_squared_error").fit(X[keep], Y[keep])
    Xt, Yt, _ = rows(test_results, test_truth)
    pred = np.clip(model.predict(Xt), lo[solved], hi[solved])
    return pred, Yt, Xt


def forward_solve(mapper, Y, W_prior=None):
    """The whole-take bounded solve of the trained mapper's forward model for targets ``Y``;
    with ``W_prior``, its mean and covariance as a Gaussian prior (rows ``σ C⁻¹``)."""
    A, T = mapper.basis_, len(Y)
    Y = Y.reshape(T, -1)
    if W_prior is not None:
        cov = np.cov(W_prior, rowvar=False)
        cov[np.diag_indices_from(cov)] += 1e-6 * np.trace(cov) / len(cov)
        P = np.sqrt(mapper.forward_mse_) * np.linalg.inv(np.linalg.cholesky(cov))
        pad = (-len(P)) % 3
        A = np.vstack([A, P, np.zeros((pad, A.shape[1]))])
        Y = np.hstack([Y, np.tile(np.concatenate([P @ W_prior.mean(axis=0), np.zeros(pad)]), (T, 1))])
    data = S.precompute(A, mapper.lo_[mapper.solved_], mapper.hi_[mapper.solved_])
    mu1, mu2 = quiet(S.choose_smoothing, data, Y)
    return quiet(S.solve_take, data, Y, mu1=mu1, mu2=mu2).w


def actor_is_not_character(tilly, actor, takes, oracle, args):
    from dam.actor.takes import key_poses

    train = [t for t, split in takes if split == "train"]
    test = [t for t, split in takes if split == "test"]
    keys_capture, keys = quiet(key_poses, tilly, actor, np.random.default_rng([0, 1]))
    t0 = time.perf_counter()
    trained = quiet(CrossMapper(rig=tilly, route="trained").fit, [t.capture for t in train], [t.truth for t in train])
    t_train = time.perf_counter() - t0
    say(f"\n### 2. Actor != character (default corpus: actor markers, tilly curves, 0.2 mm noise; "
        f"{len(train)} training takes, the same {len(test)} test takes for every route)\n")
    say(f"Trained route: fit in {t_train:.1f} s; ridge weight {trained.alpha_:.3g} (relative), cross-validated "
        f"prediction error {np.sqrt(trained.cv_mse_):.4f} per control (forward model: "
        f"{10 * np.sqrt(trained.forward_mse_):.3f} mm per coordinate); controls solved "
        f"{len(trained.solved_)} of 16 (mouthRollUpper never varies in training).\n")
    variants = {
        "key-face (keys.json)": lambda cap: quiet(CrossMapper(rig=tilly, route="key-face").fit, keys_capture, keys),
        "key-face, per frame": lambda cap: quiet(CrossMapper(rig=tilly, route="key-face", smooth=0).fit,
                                                 keys_capture, keys),
        "trained (regression + bounded temporal solve)": lambda cap: trained,
        "trained, per frame": lambda cap: trained.set_params(smooth=0),
        "geometric (similarity transfer)": lambda cap: quiet(CrossMapper(rig=tilly).fit, cap),
        "geometric + mouth scale": lambda cap: quiet(CrossMapper(rig=tilly, region_scale=True).fit, cap),
        "geometric, l2 = 0.01": lambda cap: quiet(CrossMapper(rig=tilly, l2=0.01).fit, cap),
    }
    say("| route | weight RMSE | lips vertex RMSE (mm) | marker residual RMS (mm, own space) | time per take |")
    say("|---|---|---|---|---|")
    for name, make in variants.items():
        pairs, results, t0 = [], [], time.perf_counter()
        mapper = None
        for take in test:
            if mapper is None or name.startswith("geometric"):
                mapper = make(take.capture)
            res = quiet(mapper.retarget, take.capture)
            pairs.append((res.curves.values, take.truth.values))
            results.append(res)
        dt = (time.perf_counter() - t0) / len(test)
        trained.set_params(smooth=None)
        say(f"| {name} | {pooled_rmse(pairs):.4f} | {lips_rmse_mm(tilly, pairs):.3f} | {residual_mm(results):.3f} | "
            f"{dt:.2f} s |")
        if name.startswith("trained (regression"):
            trained_results = results
    # the alternative design: the learned forward model y = A w + c inverted by the marker solve
    W_train = np.concatenate([t.truth.values for t in train])[:, trained.solved_]
    for label, prior in (("no prior", False), ("training curves as a Gaussian prior", True)):
        pairs, t0 = [], time.perf_counter()
        for take, res in zip(test, trained_results):
            w = forward_solve(trained, res.targets, W_train if prior else None)
            full = np.tile(trained.lo_, (len(w), 1))
            full[:, trained.solved_] = w
            pairs.append((full, take.truth.values))
        say(f"| trained, forward model inverted by the marker solve ({label}) | {pooled_rmse(pairs):.4f} | "
            f"{lips_rmse_mm(tilly, pairs):.3f} | | {(time.perf_counter() - t0) / len(test):.2f} s |")
    say(f"| *actor = character oracle-pipeline (section 1, default mode, 0.2 mm)* | {oracle[0.2]:.4f} | | | |")
    # the literal inverse regression, on frames where every marker is seen
    train_results = [quiet(trained.retarget, t.capture) for t in train]
    pred, Yt, _ = inverse_regression(train_results, [t.truth.values for t in train], trained_results,
                                     [t.truth.values for t in test], trained.solved_, trained.lo_, trained.hi_)
    ours = np.concatenate([res.curves.values[res.visible.all(axis=1)][:, trained.solved_] for res in trained_results])
    say(f"\nOn the {len(Yt)} test frames where every marker is seen (solved controls only): the regression alone "
        f"(RidgeCV refitted here, predictions clipped to the ranges) {np.sqrt(np.mean((pred - Yt) ** 2)):.4f}, "
        f"the trained route {np.sqrt(np.mean((ours - Yt) ** 2)):.4f}; jitter {jitter(pred):.2e} against "
        f"{jitter(ours):.2e}.")


# -- 3. dense tracks -----------------------------------------------------------------------------
def dense(args):
    from crossmap.core.rig import triangulate
    from crossmap.core.rig import head_rigid_vertices

    if not (ICT / "manifest.json").is_file():
        say(f"\n### 3. Dense tracks: skipped, {ICT} is absent")
        return
    rig = crossmap.load(ICT)
    manifest = json.loads((ICT / "manifest.json").read_text())
    face = np.arange(manifest["regions"]["face"][0], manifest["regions"]["face"][1] + 1)
    lower = face[rig.V[face, 1] < np.percentile(rig.V[face, 1], 45)]
    rng = np.random.default_rng(3)
    head = head_rigid_vertices(rig)           # the tracked head, which stabilization needs
    tracks = np.concatenate([lower, head])
    n = args.dense_frames
    W = drive_curves(rig.controls, n, 60.0, rng)
    W[:30] = 0.0                                  # a neutral start (the closest-point route needs one)
    driven = np.flatnonzero(W.max(axis=0) > 0)
    V = rig.evaluate(W)
    say(f"\n### 3. Dense tracks (ICT-FaceKit, 53 shapes; {len(driven)} jaw and mouth shapes driven; {n} frames; "
        f"{len(lower)} lower-face + {len(head)} head-rigid vertices; 0.2 mm noise, 10% missing in runs)\n")
    say("| tracks | mode | driven RMSE | undriven max abs | marker residual RMS / injected (3-D) | time |")
    say("|---|---|---|---|---|---|")
    cap, _ = record(V[:, tracks], [f"v{i}" for i in tracks], 60.0, rng, noise_mm=0.2)
    inside = np.zeros(rig.n_verts, bool)
    inside[tracks] = True
    T = triangulate(rig.F)
    T = T[inside[T].all(axis=1)]
    import igl

    L, tri, _ = igl.random_points_on_mesh(len(tracks), rig.V, T, 11)
    P = np.einsum("pc,fpcd->fpd", L, V[:, T[tri]])  # points on another sampling of the same surface
    other, _ = record(P, [f"p{i}" for i in range(P.shape[1])], 60.0, rng, noise_mm=0.2)
    for label, capture in (("v<index> (vertices)", cap), ("resampled, closest point", other)):
        for mode, smooth in (("per frame", 0), ("default", None)):
            if mode == "default" and not args.dense_default:
                continue
            t0 = time.perf_counter()
            mapper = quiet(CrossMapper(rig=rig, smooth=smooth).fit, capture)
            res = quiet(mapper.retarget, capture)
            dt = time.perf_counter() - t0
            e = res.curves.values - W
            say(f"| {label} ({mapper.method_}, face {mapper.face_}) | {mode} | {np.sqrt(np.mean(e[:, driven] ** 2)):.4f} | "
                f"{np.abs(np.delete(e, driven, axis=1)).max():.3f} | {residual_mm([res]) / (0.2 * np.sqrt(3)):.2f} | "
                f"{dt:.1f} s |")


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--takes", type=int, default=100)
    ap.add_argument("--dense-frames", type=int, default=360)
    ap.add_argument("--dense-default", action="store_true", help="also the whole-take mode at K = 53 (slow)")
    ap.add_argument("--append", action="store_true", help="append the tables to benchmarks/RESULTS.md")
    args = ap.parse_args()
    from dam.actor.takes import generate_takes

    tilly, actor = load_character("tilly"), load_character("actor")
    t0 = time.perf_counter()
    takes = list(generate_takes(args.takes, 0, tilly, actor))
    tests = [t for t, split in takes if split == "test"]
    say(f"corpus: {len(takes)} takes (seed 0) rendered in {time.perf_counter() - t0:.0f} s; "
        f"load average {os.getloadavg()[0]:.2f} on {os.cpu_count()} cores")
    oracle = actor_is_character(tilly, tests)
    actor_is_not_character(tilly, actor, takes, oracle, args)
    dense(args)
    if args.append:
        with open(RESULTS, "a", encoding="utf-8") as f:
            f.write(f"\n## Cross-mapping routes — `benchmarks/crossmap_routes.py` ({datetime.date.today().isoformat()})\n\n"
                    + "\n".join(OUT) + "\n")


if __name__ == "__main__":
    main()
