"""Peak memory of evaluating a 10-minute 60 fps take on the largest character.

Baseline: one ``Rig.evaluate`` of the whole weight array (measured on a 1-minute slice, since the
full take would need ~7.7 GB; its peak scales linearly with frames). Ours: ``Rig.iter_evaluate``
over the full 36,000 frames, reducing each chunk (per-frame lip aperture of the full mesh) so no
more than one chunk is ever alive. Peaks are measured with tracemalloc (numpy reports its
allocations to it) in this one run.

    .venv/bin/python benchmarks/evaluate_memory.py
"""

from __future__ import annotations

import time
import tracemalloc

import numpy as np

from crossmap.characters import CHARACTERS, load_character


def peak_of(fn) -> tuple[float, float]:
    tracemalloc.start()
    tracemalloc.reset_peak()
    t = time.perf_counter()
    fn()
    dt = time.perf_counter() - t
    peak = tracemalloc.get_traced_memory()[1]
    tracemalloc.stop()
    return peak / 2**20, dt


def main() -> None:
    rigs = {n: load_character(n) for n in CHARACTERS}
    name, rig = max(rigs.items(), key=lambda kv: (kv[1].n_controls, kv[1].n_verts))
    rng = np.random.default_rng(0)
    w = rng.uniform(0, 1, size=(36_000, rig.n_controls))
    up, lo = rig.region("lips_upper"), rig.region("lips_lower")

    def streamed():
        out = np.empty(len(w))
        for frames, verts in rig.iter_evaluate(w, chunk=256):
            out[frames] = np.linalg.norm(verts[:, up] - verts[:, lo], axis=2).mean(axis=1)
        return out

    minute = w[:3_600]

    def whole_minute():
        verts = rig.evaluate(minute)
        return np.linalg.norm(verts[:, up] - verts[:, lo], axis=2).mean(axis=1)

    s_peak, s_time = peak_of(streamed)
    b_peak, b_time = peak_of(whole_minute)
    b_full = b_peak * len(w) / len(minute)
    check = streamed()[:3_600]
    assert np.allclose(check, whole_minute())
    print(f"character {name}: {rig.n_verts} vertices, {rig.n_controls} controls; weights {w.shape}")
    print(f"streamed (chunk 256), 36000 frames: peak {s_peak:8.1f} MiB  {s_time:6.2f} s")
    print(f"whole array, 3600 frames:           peak {b_peak:8.1f} MiB  {b_time:6.2f} s")
    print(f"whole array, 36000 frames (linear): peak {b_full:8.1f} MiB")
    print(f"ratio whole/streamed at 36000 frames: {b_full / s_peak:.0f}x less memory streamed")


if __name__ == "__main__":
    main()
