"""Cross-mapping speed, measured as ratios on the same frames in one run.

Data: a 10-minute take at 60 fps (36,000 frames) of virtual-actor weights (the actor face's own
curves from ``dam.actor.takes.generate_takes``), rendered through a basis ``A`` with Gaussian
marker noise (0.1 mm) and 10% of the marker-frames missing in dropout runs of 3-40 frames.

- K = 16: the ``actor`` rig's 40 marker sites.
- K = 53: the ICT-FaceKit rig (``../shared/external/ict-facekit``), 50 face vertices around the
  mouth landmarks as markers; the actor's curves drive the 22 matching ARKit shapes, the others
  stay 0. Skipped with a message when ../shared is absent.

Per frame: ``crossmap.solve.solve_frames`` against a loop of ``scipy.optimize.lsq_linear`` (the
default ``trf`` and the exact ``bvls``) on the same frames, and against the floor, the
unconstrained ridge solve of the same frames (one Gram per visibility pattern, one batched
solve). Whole take: ``solve_take`` with the temporal weight from ``choose_smoothing`` against
OSQP on the same QP; peak memory by tracemalloc. BLAS is pinned to one thread for every method.
End to end: ``crossmap retarget`` in a fresh process on the take as a C3D file (the actor rig's own
sites at those weights, with head motion, noise and dropouts), then its stages timed in process.

    .venv/bin/python benchmarks/bench_crossmap.py [--frames 36000] [--lsq-frames 1000] [--osqp-frames-53 3600]
    .venv/bin/python benchmarks/bench_crossmap.py --only-end-to-end
"""

from __future__ import annotations

import os

for _var in ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ.setdefault(_var, "1")

import argparse
import json
import time
import tracemalloc
import warnings
from pathlib import Path

import numpy as np
import scipy.sparse as sp
from scipy.optimize import lsq_linear

import crossmap
from crossmap import solve as S
from crossmap.solve._banded import temporal_diagonals
from crossmap.characters import load_character

ROOT = Path(__file__).resolve().parents[1]
# ../shared beside the checkout (CI, the main tree) or beside the worktrees' folder.
ICT = next((d / "shared" / "external" / "ict-facekit" for d in (ROOT.parent, ROOT.parent.parent)
            if (d / "shared").is_dir()), ROOT.parent / "shared" / "external" / "ict-facekit")
NOISE_CM = 0.01
ICT_MAP = {"mouthUpperUp": ("mouthUpperUp_L", "mouthUpperUp_R"),
           "mouthLowerDown": ("mouthLowerDown_L", "mouthLowerDown_R"),
           "mouthPress": ("mouthPress_L", "mouthPress_R"), "cheekPuff": ("cheekPuff_L", "cheekPuff_R")}


def actor_curves(n_frames: int) -> tuple[np.ndarray, tuple[str, ...]]:
    from dam.actor.takes import generate_takes

    actor = load_character("actor")
    out, total = [], 0
    for take, _ in generate_takes(127, 0, load_character("tilly"), actor):
        out.append(take.actor.values)
        total += len(take.actor.values)
        if total >= n_frames:
            break
    return np.concatenate(out)[:n_frames], actor.controls


def dropouts(rng, n_frames: int, n_markers: int, fraction: float = 0.1) -> np.ndarray:
    """(n_frames, n_markers) visibility with runs of 3-40 missing frames covering ~``fraction``."""
    vis = np.ones((n_frames, n_markers), bool)
    rate = fraction / 21.5
    for k in range(n_markers):
        for s in np.flatnonzero(rng.uniform(size=n_frames) < rate):
            vis[s:s + rng.integers(3, 41), k] = False
    return vis


def render(A, W, rng):
    Y = W @ A.T + NOISE_CM * rng.standard_normal((len(W), A.shape[0]))
    vis = dropouts(rng, len(W), A.shape[0] // 3)
    Y[np.repeat(~vis, 3, axis=1)] = np.nan
    return Y


def problem_actor(W):
    rig = load_character("actor")
    A = rig.site_basis().transpose(1, 2, 0).reshape(-1, rig.n_controls)
    return "K=16 actor sites", A, rig.ranges, W, dict(l2=0.0, l1=0.0)


def problem_ict(W, names):
    from scipy.spatial import cKDTree

    rig = crossmap.load(ICT)
    manifest = json.loads((ICT / "manifest.json").read_text())
    mouth = np.array(manifest["landmarks_68"][48:68])
    face = np.arange(*manifest["regions"]["face"])
    near = face[cKDTree(rig.V[mouth]).query(rig.V[face])[0] < 1.0]
    chosen = [int(mouth[0])]                 # farthest-point sampling: 50 spread-out vertices
    dist = np.linalg.norm(rig.V[near] - rig.V[chosen[0]], axis=1)
    while len(chosen) < 50:
        i = int(np.argmax(dist))
        chosen.append(int(near[i]))
        dist = np.minimum(dist, np.linalg.norm(rig.V[near] - rig.V[near[i]], axis=1))
    A = rig.B[:, chosen, :].transpose(1, 2, 0).reshape(-1, rig.n_controls)
    Wi = np.zeros((len(W), rig.n_controls))
    for j, name in enumerate(names):
        for target in ICT_MAP.get(name, (name,)):
            Wi[:, rig.index(target)] = W[:, j]
    scale = float(np.einsum("ij,ij->", A, A)) / rig.n_controls
    # Brow and eye shapes barely move the mouth: a little L2 and L1 keep them determined (at 0).
    return "K=53 ICT-FaceKit mouth vertices", A, rig.ranges, Wi, dict(l2=1e-4 * scale, l1=1e-4 * scale)


def best_of(fn, repeat=3):
    times, out = [], None
    for _ in range(repeat):
        t = time.perf_counter()
        out = fn()
        times.append(time.perf_counter() - t)
    return min(times), out


def ridge_floor(data, Y):
    """The unconstrained ridge solve of the same frames: one Gram per visibility pattern, batched."""
    T, K, m = len(Y), data.n_controls, data.n_markers
    nan = np.isnan(Y)
    vis = ~nan[:, ::3]
    b = np.where(nan, 0.0, Y) @ data.A - 0.5 * data.l1
    packed = np.packbits(vis, axis=1)
    _, first, inv = np.unique(packed.view(np.dtype((np.void, packed.shape[1]))).ravel(),
                              return_index=True, return_inverse=True)
    H = (vis[first].astype(float) @ data.gram.reshape(m, K * K)).reshape(-1, K, K) + data.l2 * np.eye(K)
    w = np.empty((T, K))
    step = max(64, (1 << 19) // (K * K))     # ~4 MB chunks stay in cache
    for a in range(0, T, step):
        w[a:a + step] = np.linalg.solve(H[inv.ravel()[a:a + step]], b[a:a + step, :, None])[:, :, 0]
    return w


def lsq_loop(data, Y, method):
    """lsq_linear per frame on the same problem (rows of unseen markers dropped, L2 as stacked rows,
    L1 folded into their right-hand side)."""
    K = data.n_controls
    out = np.empty((len(Y), K))
    extra_A = np.sqrt(data.l2) * np.eye(K) if data.l2 > 0 else np.zeros((0, K))
    extra_y = np.full(K, -data.l1 / (2 * np.sqrt(data.l2))) if data.l2 > 0 else np.zeros(0)
    kw = dict(method="bvls", tol=1e-12, max_iter=1000) if method == "bvls" else {}
    for i, y in enumerate(Y):
        seen = ~np.isnan(y)
        out[i] = lsq_linear(np.vstack([data.A[seen], extra_A]), np.concatenate([y[seen], extra_y]),
                            bounds=(data.lo, data.hi), **kw).x
    return out


def osqp_take(data, Y, mu1, mu2, eps):
    import osqp

    T, K = len(Y), data.n_controls
    vis = ~np.isnan(Y[:, ::3])
    t0 = time.perf_counter()
    blocks = np.einsum("tm,mkl->tkl", vis.astype(float), data.gram) + data.l2 * np.eye(K)
    rows = np.repeat(np.arange(T * K).reshape(T, K, 1), K, axis=2)
    cols = np.repeat(np.arange(T * K).reshape(T, 1, K), K, axis=1)
    L = temporal_diagonals(T, mu1, mu2)
    Lm = sp.diags([L[2][:T - 2], L[1][:T - 1], L[0], L[1][:T - 1], L[2][:T - 2]], [-2, -1, 0, 1, 2])
    Q = sp.coo_matrix((blocks.ravel(), (rows.ravel(), cols.ravel())), shape=(T * K, T * K)) + sp.kron(Lm, sp.eye(K))
    c = np.where(np.isnan(Y), 0.0, Y) @ (data.A * np.repeat(data.marker_confidence, 3)[:, None]) - data.l1 / 2
    solver = osqp.OSQP()
    solver.setup(P=sp.triu(2 * Q, format="csc"), q=-2 * c.ravel(), A=sp.eye(T * K, format="csc"),
                 l=np.tile(data.lo, T), u=np.tile(data.hi, T), eps_abs=eps, eps_rel=eps,
                 max_iter=1_000_000, verbose=False)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        res = solver.solve()
    return time.perf_counter() - t0, res.x.reshape(T, K), res.info.status


def peak_mib(fn):
    tracemalloc.start()
    fn()
    peak = tracemalloc.get_traced_memory()[1]
    tracemalloc.stop()
    return peak / 2 ** 20


def bench(label, A, ranges, W, reg, args, rng):
    print(f"\n## {label}: {len(W)} frames, A {A.shape}, l2={reg['l2']:.3g}, l1={reg['l1']:.3g}")
    Y = render(A, W, rng)
    data = S.precompute(A, ranges[:, 0], ranges[:, 1], **reg)
    print(f"missing marker-frames {np.isnan(Y[:, ::3]).mean():.1%}, visibility patterns "
          f"{len(np.unique(np.isnan(Y[:, ::3]), axis=0))}")
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", S.UnderdeterminedWarning)
        t_floor, _ = best_of(lambda: ridge_floor(data, Y))
        t_ours, sol = best_of(lambda: S.solve_frames(data, Y))
        sub = Y[:args.lsq_frames]
        t_sub, sol_sub = best_of(lambda: S.solve_frames(data, sub))
    t0 = time.perf_counter()
    ref_trf = lsq_loop(data, sub, "trf")
    t_trf = time.perf_counter() - t0
    t0 = time.perf_counter()
    ref_bvls = lsq_loop(data, sub, "bvls")
    t_bvls = time.perf_counter() - t0
    n, ns = len(Y), len(sub)
    print("\n### per frame (mu1 = mu2 = 0)")
    print("| method | frames | time | µs/frame | ratio to ours |")
    print("|---|---|---|---|---|")
    us = 1e6 * t_ours / n
    for name, t, k in (("ridge floor (unconstrained, same frames)", t_floor, n),
                       ("ours solve_frames", t_ours, n), (f"ours solve_frames, first {ns}", t_sub, ns),
                       ("lsq_linear loop, trf (default)", t_trf, ns), ("lsq_linear loop, bvls", t_bvls, ns)):
        print(f"| {name} | {k} | {t:.3f} s | {1e6 * t / k:.1f} | {1e6 * t / k / us:.2f} |")
    print(f"ours: {sol.iterations} active-set steps, max relative KKT {sol.kkt:.1e}, flagged {int(sol.flagged.sum())}; "
          f"max |ours - bvls| {np.abs(sol_sub.w - ref_bvls).max():.1e}, max |ours - trf| {np.abs(sol_sub.w - ref_trf).max():.1e}")
    print(f"=> {t_trf / ns / (t_ours / n):.0f}x faster than lsq_linear (trf), {t_bvls / ns / (t_ours / n):.0f}x than bvls; "
          f"{t_ours / t_floor:.2f}x the ridge floor")

    print("\n### whole take (temporal terms)")
    t0 = time.perf_counter()
    mu1, mu2 = S.choose_smoothing(data, Y)
    t_choose = time.perf_counter() - t0
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", S.UnderdeterminedWarning)
        t0 = time.perf_counter()
        take = S.solve_take(data, Y, mu1=mu1, mu2=mu2)
        t_take = time.perf_counter() - t0
        peak = peak_mib(lambda: S.solve_take(data, Y, mu1=mu1, mu2=mu2))
    rmse = lambda w: float(np.sqrt(((w - W) ** 2).mean()))
    print(f"choose_smoothing: mu1 = {mu1:.3g}, mu2 = {mu2:.3g} in {t_choose:.2f} s")
    print(f"ours solve_take: {t_take:.2f} s (incl. the per-frame warm start), {take.iterations} banded factorizations, "
          f"max relative KKT {take.kkt:.1e}, peak memory {peak:.0f} MiB (tracemalloc)")
    print(f"weight RMSE: per frame {rmse(sol.w):.4f}, whole take {rmse(take.w):.4f} ({1 - rmse(take.w) / rmse(sol.w):.0%} lower)")
    n_osqp = args.osqp_frames_53 if data.n_controls > 16 else len(Y)
    if args.skip_osqp:
        return
    Yo = Y[:n_osqp]
    if n_osqp < len(Y):
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", S.UnderdeterminedWarning)
            t_take, take = best_of(lambda: S.solve_take(data, Yo, mu1=mu1, mu2=mu2), repeat=1)
        print(f"OSQP on the first {n_osqp} frames (the whole take is too large for it here); "
              f"ours on them: {t_take:.2f} s, KKT {take.kkt:.1e}")
    print("| method | frames | time | max |w - ours| | max relative KKT | ratio to ours |")
    print("|---|---|---|---|---|---|")
    print(f"| ours solve_take | {n_osqp} | {t_take:.2f} s | 0 | {take.kkt:.1e} | 1 |")
    for eps in args.osqp_eps:
        t_o, w_o, status = osqp_take(data, Yo, mu1, mu2, eps)
        kkt_o = S.kkt_residual(data, Yo, w_o, mu1=mu1, mu2=mu2).max()
        print(f"| OSQP eps {eps:g} ({status}) | {n_osqp} | {t_o:.1f} s | {np.abs(np.clip(w_o, data.lo, data.hi) - take.w).max():.3f} "
              f"| {kkt_o:.1e} | {t_o / t_take:.1f} |")


def end_to_end(W, rig, args):
    """``crossmap retarget take.c3d --rig meshes/actor --out take.csv`` on the whole take, as a user
    runs it (a fresh process), then the same stages timed in this process."""
    import subprocess
    import sys
    import tempfile

    sys.path.insert(0, str(ROOT / "tests"))
    from capture_sim import record

    from crossmap.markers.labels import gather
    from crossmap.headframe.take import stabilize_take
    from crossmap.mapper.estimator import CrossMapper

    print(f"\n## crossmap retarget end to end (read C3D, solve, write CSV): {len(W)} frames")
    capture, _ = record(rig.site_positions(W), rig.sites.labels, 60.0, np.random.default_rng(7),
                        noise_mm=NOISE_CM * 10, missing=0.1)
    print(f"capture: the actor rig's own {capture.n_markers} sites at the actor weights, head motion, "
          f"{NOISE_CM * 10:g} mm noise, {np.isnan(capture.points[..., 0]).mean():.1%} of marker-frames missing")
    with tempfile.TemporaryDirectory() as tmp:
        c3d, csv = Path(tmp) / "take.c3d", Path(tmp) / "take.csv"
        crossmap.save(capture, c3d)
        print(f"take.c3d: {c3d.stat().st_size / 2 ** 20:.1f} MiB; load average before: {os.getloadavg()[0]:.2f}")
        command = [str(Path(sys.executable).with_name("crossmap")), "retarget", str(c3d), "--rig",
                   str(ROOT / "meshes" / "actor"), "--out", str(csv), "--quiet"]
        runs = []
        for _ in range(args.e2e_repeat):
            t0 = time.perf_counter()
            done = subprocess.run(command, capture_output=True, text=True)
            runs.append(time.perf_counter() - t0)
            if done.returncode:
                raise SystemExit(f"crossmap retarget failed: {done.stderr}")
        print(f"`crossmap retarget take.c3d --rig meshes/actor --out take.csv` (fresh process): "
              f"{', '.join(f'{t:.2f}' for t in runs)} s (best {min(runs):.2f} s; {done.stderr.strip()})")
        stages = {}
        t0 = time.perf_counter()
        cap = crossmap.load(c3d)
        stages["read C3D"] = time.perf_counter() - t0
        t0 = time.perf_counter()
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            mapper = CrossMapper(rig=rig).fit(cap)
            stages["fit (correspondence, head frame)"] = time.perf_counter() - t0
            t0 = time.perf_counter()
            X = gather(cap, mapper.labels_, rig.units)
            stab = stabilize_take(X, mapper.rigid_, reference=mapper.reference_)
            stages["stabilize + smooth head poses"] = time.perf_counter() - t0
            Y = (stab.X - mapper.neutral_).reshape(len(X), -1)
            data = S.precompute(mapper.basis_, rig.ranges[:, 0], rig.ranges[:, 1])
            t0 = time.perf_counter()
            mu1, mu2 = S.choose_smoothing(data, Y)
            stages["choose_smoothing"] = time.perf_counter() - t0
            t0 = time.perf_counter()
            sol = S.solve_take(data, Y, mu1=mu1, mu2=mu2)
            stages["solve_take"] = time.perf_counter() - t0
        t0 = time.perf_counter()
        crossmap.save(crossmap.Curves(sol.w, rig.controls, cap.fps), csv)
        stages["write CSV"] = time.perf_counter() - t0
        print("| stage (in process) | time |\n|---|---|")
        for name, t in stages.items():
            print(f"| {name} | {t:.2f} s |")
        print(f"| total | {sum(stages.values()):.2f} s |")
        rmse = float(np.sqrt(((crossmap.load(csv).values - W) ** 2).mean()))
        print(f"weight RMSE of the written curves against the truth: {rmse:.4f}; KKT {sol.kkt:.1e}")


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--frames", type=int, default=36000)
    ap.add_argument("--lsq-frames", type=int, default=1000)
    ap.add_argument("--osqp-frames-53", type=int, default=3600)
    ap.add_argument("--osqp-eps", type=float, nargs="*", default=[1e-5, 1e-3])
    ap.add_argument("--skip-osqp", action="store_true")
    ap.add_argument("--only-end-to-end", action="store_true", help="skip the solver comparisons")
    ap.add_argument("--e2e-repeat", type=int, default=3, help="end-to-end runs (fresh processes)")
    args = ap.parse_args()
    W, names = actor_curves(args.frames)
    rng = np.random.default_rng(0)
    if not args.only_end_to_end:
        bench(*problem_actor(W), args, rng)
        if ICT.is_dir():
            bench(*problem_ict(W, names), args, rng)
        else:
            print(f"\n## K=53 ICT-FaceKit: skipped, {ICT} is absent")
    end_to_end(W, load_character("actor"), args)


if __name__ == "__main__":
    main()
