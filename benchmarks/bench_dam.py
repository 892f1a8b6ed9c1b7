"""DAM training and synthesis speed, as ratios in one run.

- Training: the default DAM on the default virtual-actor corpus (80 training takes, tilly's 16
  controls), against the paper's 50-60 minutes per control and the issue's 30 s budget; one EM
  iteration against the same iteration computed with dense numpy (every frame against every
  phone of its take).
- Synthesis: seconds per phoneme, A* included, at 60 fps for all 16 controls, on a 10,000-phone
  sequence, against the paper's 0.8 ms, the issue's 20 µs, and the dense numpy evaluation of the
  same sum (``dam.model.dense.concatenate_dense``) on a shorter sequence (dense cost per phoneme
  grows with the sequence's length).

One core: BLAS is pinned to one thread before numpy loads. Times are CPU seconds of this process
(the machine is shared, so wall time is printed too).

    .venv/bin/python benchmarks/bench_dam.py
"""

import copy
import os

for _var in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ[_var] = "1"

import subprocess  # noqa: E402
import sys  # noqa: E402
import time  # noqa: E402
import warnings  # noqa: E402

import numpy as np  # noqa: E402
from threadpoolctl import threadpool_limits  # noqa: E402

from crossmap.characters import load_character  # noqa: E402
from dam.actor.takes import generate_takes  # noqa: E402
from dam.model import dominance as dm  # noqa: E402
from dam.model.animeme import animeme  # noqa: E402
from dam.model.dam import CV_SELECTED as SELECTED  # noqa: E402  (benchmarks/dam_select.py's choice)
from dam.model.dam import DAM  # noqa: E402
from dam.model.dense import concatenate_dense  # noqa: E402
from dam.model.design import design_matrix  # noqa: E402
from dam.model.stack import stack_takes  # noqa: E402
from dam.model.train import normal_equations, solve_normal  # noqa: E402
from dam.phones.alignment import Alignment  # noqa: E402
from dam.synthesis.request import phone_indices  # noqa: E402
from dam.synthesis.synth import choose_modes, synthesize  # noqa: E402

PAPER_TRAIN_S_PER_CONTROL = 55 * 60.0     # "about 50~60 minutes per control"
PAPER_SYNTH_S_PER_PHONE = 0.8e-3
TARGET_TRAIN_S = 90.0                     # issue 15: training with the cross-validated selection
#: The DAM before issue 15 (DESIGN.md's starting point, unregularized), for the animemes' excursions.
BEFORE = dict(max_modes=3, exponent=2.0, clamp=1.0, cutoff=1e-6, shrink_level=0.0, shrink_shape=0.0,
              sigma_prior=0.0, magnitude=False, timebase=0.0)
TARGET_SYNTH_S_PER_PHONE = 20e-6
#: Runs of each synthesis timing, the fastest kept: a shared machine's bursts of load (up to 1.6x
#: here) hit single runs of a few hundred milliseconds, rarely ten in a row.
SYNTH_REPEAT = 10


def animeme_excursions(model, lo=-0.25, hi=1.25):
    """Fraction of (unit, control) animemes leaving [lo, hi] on their own phone (u in [0, 1]), and
    the extremes: compensating basis functions rather than mouth shapes, where they are many."""
    u = np.linspace(0.0, 1.0, 41)
    A = animeme(u[None, None, :], model.coef[:, :, None, :].repeat(len(u), axis=2), clamp=model.settings["clamp"])
    return float(((A.min(axis=2) < lo) | (A.max(axis=2) > hi)).mean()), float(A.min()), float(A.max())


def timed(fn, *args, repeat=1, **kw):
    best_cpu, best_wall, out = np.inf, np.inf, None
    for _ in range(repeat):
        c0, w0 = time.process_time(), time.perf_counter()
        out = fn(*args, **kw)
        best_cpu, best_wall = min(best_cpu, time.process_time() - c0), min(best_wall, time.perf_counter() - w0)
    return out, best_cpu, best_wall


def same_model(a, b) -> bool:
    """Whether two trained DAMs have the same animemes, widths and magnitudes to the bit."""
    return all(np.array_equal(getattr(a, name), getattr(b, name)) for name in ("coef", "sigma", "magnitude"))


def long_alignment(takes, n_phones):
    """Test takes' phones strung together (repeated) to ``n_phones``."""
    phones, t = [], 0.0
    while len(phones) < n_phones:
        for take in takes:
            for p in take.alignment.phones:
                phones.append((t, t + p.duration, p.label))
                t += p.duration
                if len(phones) == n_phones:
                    return Alignment(phones)
    return Alignment(phones)


def dense_em_iteration(stack, k, units, n_units, sigma, s, log_alpha=0.0):
    """One E-step of control k the plain way: each take's dense design matrix, dense normal equations
    (``sigma``, ``log_alpha``: per label)."""
    n1 = s["degree"] + 1
    G = np.zeros((n_units * n1, n_units * n1))
    b = np.zeros(n_units * n1)
    for f0, f1, p0, p1 in zip(stack.frame_bounds[:-1], stack.frame_bounds[1:], stack.phone_bounds[:-1],
                              stack.phone_bounds[1:]):
        t = stack.times[f0:f1]
        u = (t[:, None] - stack.starts[p0:p1]) / stack.durations[p0:p1]
        x = np.abs(u - s["centre"]) * dm.time_scale(stack.durations[p0:p1], s["timebase"])
        la = np.asarray(log_alpha)[stack.labels[p0:p1]] if np.ndim(log_alpha) else 0.0
        D = np.exp(la - x ** s["exponent"] / (sigma[stack.labels[p0:p1]] ** 2 + s["eps"]))
        W = D / (D.sum(axis=1, keepdims=True) + s["delta"])
        P = np.clip(u, -s["clamp"], 1 + s["clamp"])[:, :, None] ** np.arange(n1)
        X = np.zeros((f1 - f0, n_units * n1))
        cols = (units[p0:p1, None] * n1 + np.arange(n1)).ravel()
        np.add.at(X, (slice(None), cols), (W[:, :, None] * P).reshape(f1 - f0, -1))
        G += X.T @ X
        b += X.T @ stack.values[f0:f1, k]
    return solve_normal(G, b)


def main():
    print(f"numpy {np.__version__}, BLAS threads pinned to 1, CPU seconds (wall in brackets)\n")
    tilly, actor = load_character("tilly"), load_character("actor")
    takes = list(generate_takes(100, 0, tilly, actor))
    train = [t for t, s in takes if s == "train"]
    test = [t for t, s in takes if s == "test"]
    curves, aligns = [t.truth for t in train], [t.alignment for t in train]
    n_frames = sum(c.n_frames for c in curves)

    with threadpool_limits(1):
        est, cpu, wall = timed(DAM().fit, aligns, curves)
        m = est.model_
        K = len(m.controls)
        print(f"training, default DAM ({K} controls, {len(curves)} takes, {n_frames} frames, "
              f"{m.training['n_phones']} phones, {int(m.n_modes.sum())} modes over {len(m.phones)} phones)")
        print(f"  {cpu:.1f} s [{wall:.1f} s]  = {cpu / K:.2f} s per control; EM iterations "
              f"{sum(m.training['em_iterations'])}, hard-EM rounds {m.training['rounds']}")
        print(f"  vs paper (55 min/control x {K}): {cpu / (PAPER_TRAIN_S_PER_CONTROL * K):.2e}  "
              f"(speed-up {PAPER_TRAIN_S_PER_CONTROL * K / cpu:,.0f}x)")
        print(f"  vs the 90 s target (selection included): {cpu / TARGET_TRAIN_S:.2f}; chosen prior on sigma "
              f"{m.settings['sigma_prior']:g} s, modes {m.settings['max_modes']}")
        # the target is on 2 cores: the selection's refits and the controls' EM in two processes (the same model)
        two, _, wall2 = timed(DAM(n_jobs=2).fit, aligns, curves)
        print(f"  n_jobs=2: {wall2:.1f} s wall (one process: {wall:.1f} s; ratio {wall2 / wall:.2f}); vs the 90 s "
              f"target: {wall2 / TARGET_TRAIN_S:.2f}; same model: {same_model(two.model_, m)}")
        chosen = {k: m.settings[k] for k in ("sigma_prior", "timebase", "max_modes")}
        em = {n: timed(DAM(n_jobs=n, **chosen).fit, aligns, curves) for n in (1, 2)}
        print(f"  the training without the selection (its choices given): n_jobs=2 {em[2][2]:.1f} s wall, one "
              f"process {em[1][2]:.1f} s (ratio {em[2][2] / em[1][2]:.2f}); same model: "
              f"{same_model(em[1][0].model_, em[2][0].model_)}")
        before, cpu_b, _ = timed(DAM(**BEFORE).fit, aligns, curves)
        for name, model in (("default", m), ("before issue 15", before.model_)):
            frac, lo, hi = animeme_excursions(model)
            print(f"  {name} DAM: {100 * frac:.1f}% of the animemes leave [-0.25, 1.25] on their own phone "
                  f"(extremes {lo:.2f}, {hi:.2f})" + (f"; training {cpu_b:.1f} s" if model is not m else ""))

        # one E-step, ours vs dense, at the trained widths of control 0
        stack = stack_takes(aligns, curves)
        units = np.zeros(len(stack.labels), dtype=np.int64) + stack.labels
        sigma = m.sigma[:, 0]
        log_alpha = np.log(m.magnitude[:, 0])
        s = m.settings

        def ours():
            dom = stack.dominance(np.log(sigma), s, log_alpha)
            X = design_matrix(dom, units, len(stack.phones), s["degree"], clamp=s["clamp"])
            return solve_normal(*normal_equations(X, stack.values[:, 0], 0.0, s["degree"] + 1))

        a_ours, cpu_o, _ = timed(ours, repeat=3)
        a_dense, cpu_d, _ = timed(dense_em_iteration, stack, 0, units, len(stack.phones), sigma,
                                  {**s, "rho": 0.0}, log_alpha, repeat=1)
        print(f"  one E-step (jawOpen, single mode): {cpu_o * 1e3:.0f} ms vs dense numpy {cpu_d * 1e3:.0f} ms "
              f"-> ratio {cpu_o / cpu_d:.3f}; max coefficient difference {np.abs(a_ours - a_dense).max():.1e}")

        # synthesis
        n_long = 10_000
        long = long_alignment(test, n_long)
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            out, cpu_s, wall_s = timed(synthesize, m, long, 60.0, repeat=SYNTH_REPEAT)
            idx, _ = phone_indices(m.phones, m.counts, long.labels)
            _, cpu_a, _ = timed(choose_modes, m, idx, long.labels, long.durations, repeat=SYNTH_REPEAT)
        per = cpu_s / n_long
        multi = int((m.n_modes[idx] > 1).sum())
        print(f"\nsynthesis, {n_long} phones ({long.end:.0f} s of speech, {out.n_frames} frames at 60 fps, "
              f"{K} controls, {multi} phones with several modes)")
        print(f"  {per * 1e6:.1f} us per phoneme [{wall_s / n_long * 1e6:.1f} us wall], of which A* "
              f"{cpu_a / n_long * 1e6:.1f} us")
        print(f"  vs paper 0.8 ms: {per / PAPER_SYNTH_S_PER_PHONE:.4f} "
              f"(speed-up {PAPER_SYNTH_S_PER_PHONE / per:,.0f}x)")
        print(f"  vs the 20 us target: {per / TARGET_SYNTH_S_PER_PHONE:.2f}")
        # the concatenation against its dense evaluation: the bilabials' closure and seal, which
        # change the curves after it, left out
        bare = copy.copy(m)
        bare.closure = bare.seal = None
        for n_short in (100, 300):
            short = long_alignment(test, n_short)
            with warnings.catch_warnings():
                warnings.simplefilter("ignore")
                ours_s, cpu_os, _ = timed(synthesize, bare, short, 60.0, repeat=SYNTH_REPEAT)
                idx_s, _ = phone_indices(m.phones, m.counts, short.labels)
                modes = choose_modes(m, idx_s, short.labels, short.durations)
            u = m.unit_offset[idx_s] + modes
            dense, cpu_ds, _ = timed(concatenate_dense, ours_s.times, short.starts, short.durations,
                                     m.sigma[idx_s], m.coef[u], eps=s["eps"], delta=s["delta"], centre=s["centre"],
                                     exponent=s["exponent"], clamp=s["clamp"], log_magnitude=np.log(m.magnitude[idx_s]),
                                     timebase=s["timebase"], sigma_after=m.sigma_after[idx_s])
            # a bare model synthesizes unclipped; the difference left is the cut-off's truncation
            err = np.abs(dense - ours_s.values).max()
            print(f"  {n_short} phones: ours {cpu_os / n_short * 1e6:.1f} us/phoneme vs dense numpy "
                  f"{cpu_ds / n_short * 1e6:.0f} us/phoneme (modes fixed) -> ratio {cpu_os / cpu_ds:.4f}; "
                  f"max difference {err:.1e}")
        scale = []
        for n in (1000, 3000, 10000):
            al = long_alignment(test, n)
            with warnings.catch_warnings():
                warnings.simplefilter("ignore")
                _, c, _ = timed(synthesize, m, al, 60.0, repeat=SYNTH_REPEAT)
            scale.append(c / n * 1e6)
        print(f"  linear scaling, us per phoneme at 1k / 3k / 10k phones: {' / '.join(f'{v:.1f}' for v in scale)}")

        # the configuration benchmarks/dam_select.py chose (heavier-tailed dominance: more phones per frame)
        sel, cpu_t, wall_t = timed(DAM(**SELECTED).fit, aligns, curves)
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            _, cpu_ss, _ = timed(synthesize, sel.model_, long, 60.0, repeat=SYNTH_REPEAT)
        per_sel = cpu_ss / n_long
        print(f"\nselected DAM {SELECTED}: training {cpu_t:.1f} s [{wall_t:.1f} s] "
              f"(vs 90 s: {cpu_t / TARGET_TRAIN_S:.2f}); synthesis {per_sel * 1e6:.1f} us per phoneme "
              f"(vs 20 us: {per_sel / TARGET_SYNTH_S_PER_PHONE:.2f}, vs paper: {per_sel / PAPER_SYNTH_S_PER_PHONE:.4f})")

    starts = {}
    for stmt in ("import dam.synthesis.synth", "import dam.synthesis.synth, dam.model.dam"):
        t0 = time.perf_counter()
        subprocess.run([sys.executable, "-c", stmt], check=True)
        starts[stmt] = time.perf_counter() - t0
    print("\nstart-up (fresh interpreter, wall): " + "; ".join(f"{k}: {v:.2f} s" for k, v in starts.items()))
    cli_overhead(est, test, n_long)


def cli_overhead(est, test, n_long: int, repeat: int = 5) -> None:
    """``dam synth`` on an n_long-phone TextGrid against the same command on a one-sentence TextGrid
    (its start-up: interpreter, imports, model file): the extra time per phoneme. The two commands
    alternate and the fastest of each counts, so a busy moment hits neither alone."""
    import tempfile
    from pathlib import Path

    from dam.phones.alignment import read_textgrid, write_textgrid
    from dam.model.file import save_model

    dam_cli = Path(sys.executable).with_name("dam")
    with tempfile.TemporaryDirectory() as tmp:
        tmp = Path(tmp)
        save_model(est, tmp / "m.npz")
        write_textgrid(test[0].alignment, tmp / "short.TextGrid")
        write_textgrid(long_alignment(test, n_long), tmp / "long.TextGrid")
        counts = {name: len(read_textgrid(tmp / f"{name}.TextGrid")) for name in ("short", "long")}
        for suffix in (".npz", ".csv"):
            walls = {"short": np.inf, "long": np.inf}
            for _ in range(repeat):
                for name in walls:
                    t0 = time.perf_counter()
                    subprocess.run([str(dam_cli), "synth", str(tmp / "m.npz"), "--textgrid",
                                    str(tmp / f"{name}.TextGrid"), "--out", str(tmp / f"{name}{suffix}")],
                                   check=True, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
                    walls[name] = min(walls[name], time.perf_counter() - t0)
            per = (walls["long"] - walls["short"]) / (counts["long"] - counts["short"])
            print(f"dam synth command, TextGrid in, {suffix} out (wall, best of {repeat}): {counts['short']} phones "
                  f"{walls['short']:.2f} s (start-up), {counts['long']} phones {walls['long']:.2f} s -> "
                  f"{per * 1e6:.1f} us per phoneme over start-up (vs the 50 us target: {per / 50e-6:.2f})")


if __name__ == "__main__":
    main()
