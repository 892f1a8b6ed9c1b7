"""Are the virtual actor's per-phone modes real? A figure and a table.

For every phone with styles, the per-occurrence ground-truth curves (mean control weights over
the phone, all controls) of the default corpus are clustered with k-means (k = number of styles)
and compared with the style each occurrence was drawn with (adjusted Rand index, 1 = perfect).
Writes ``benchmarks/corpus_modes.png``: occurrences of eight phones on their first two principal
components, coloured by drawn style.

    .venv/bin/python benchmarks/corpus_modes.py
"""

from __future__ import annotations

from pathlib import Path

import matplotlib
import numpy as np
from sklearn.cluster import KMeans
from sklearn.metrics import adjusted_rand_score

from crossmap.characters import load_character
from crossmap.io.atomic import atomic_file
from dam.actor.articulation import STYLES
from dam.actor.takes import generate_takes, phone_occurrences

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402  (after choosing the off-screen backend)

ROOT = Path(__file__).resolve().parents[1]


def main() -> None:
    takes = [t for t, _ in generate_takes(100, 0, load_character("tilly"), load_character("actor"))]
    rows = []
    for phone in sorted(STYLES):
        Z, styles = phone_occurrences(takes, phone)
        k = len(set(styles))
        ari = adjusted_rand_score(styles, KMeans(k, n_init=10, random_state=0).fit_predict(Z))
        rows.append((phone, len(Z), k, ari, Z, np.asarray(styles)))
    rows.sort(key=lambda r: -r[3])
    print("phone  n_occ  styles  ARI(k-means vs drawn style)")
    for phone, n, k, ari, _, _ in rows:
        print(f"{phone:5s}  {n:5d}  {k:6d}  {ari:6.2f}")
    print(f"phones with ARI >= 0.8: {sum(r[3] >= 0.8 for r in rows)}")

    fig, axes = plt.subplots(2, 4, figsize=(14, 6.5))
    for ax, (phone, n, _, ari, Z, styles) in zip(axes.ravel(), rows[:8]):
        Zc = Z - Z.mean(axis=0)
        _, _, vt = np.linalg.svd(Zc, full_matrices=False)
        pc = Zc @ vt[:2].T
        for s in sorted(set(styles)):
            ax.scatter(*pc[styles == s].T, s=10, label=s)
        ax.set_title(f"{phone}: {n} occurrences, ARI {ari:.2f}")
        ax.legend(fontsize=7)
        ax.set_xlabel("PC1")
        ax.set_ylabel("PC2")
    fig.suptitle("Virtual actor: per-occurrence character curves (mean weights over the phone) by drawn style")
    fig.tight_layout()
    with atomic_file(ROOT / "benchmarks" / "corpus_modes.png", "wb") as f:
        fig.savefig(f, format="png", dpi=90)
    print("wrote benchmarks/corpus_modes.png")


if __name__ == "__main__":
    main()
