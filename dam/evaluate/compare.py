"""Training every method on the same takes and scoring them on held-out takes.

:func:`compare` is what ``dam compare`` wraps: it fits DAM, Cohen–Massaro, MMM and phone-mean on the
training pairs, synthesizes the test alignments, and scores them with :func:`dam.evaluate.metrics.score`.
:func:`cross_validate` scores one estimator by K-fold cross-validation over takes, for choosing
hyper-parameters on the training split only.

A few test takes make a noisy verdict, so :meth:`Comparison.against` gives each method's NRMSE
relative to the DAM's with its 95% interval over resamples of the test takes (every method scored
on the same ones), and the table says it.
"""

from __future__ import annotations

import os
import time
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field

import numpy as np
from sklearn.base import clone

from crossmap.core.curves import Curves

from dam.baselines.cohen_massaro import CohenMassaro
from dam.baselines.mmm import MMM
from dam.baselines.phone_mean import PhoneMean
from dam.checks import LENGTH_TOLERANCE_FRAMES
from dam.errors import DamError
from dam.evaluate.metrics import Scores, _num, bootstrap_weights, resampled_nrmse, score
from dam.model.dam import DAM

__all__ = ["METHODS", "Comparison", "compare", "cross_validate", "format_table", "predict_frames"]

#: The methods of the comparison, in table order; phone-mean is the floor the others must beat.
METHODS = {"dam": DAM, "cohen_massaro": CohenMassaro, "mmm": MMM, "phone_mean": PhoneMean}
_TITLES = {"dam": "DAM", "cohen_massaro": "Cohen-Massaro", "mmm": "MMM", "phone_mean": "phone-mean"}
#: Resamples of the test takes behind :meth:`Comparison.against`'s intervals, and the fewest test
#: takes that get one (two takes make three distinct resamples: no interval worth the name).
RESAMPLES, MIN_INTERVAL_TAKES = 2000, 3


def predict_frames(est, alignment, reference: Curves, *, rig=None) -> Curves:
    """``est.predict(alignment)`` on the frames of ``reference``: what is scored against it.

    Synthesis runs from 0 s to the phones' end, while a take's curves may start later and end up
    to :data:`dam.checks.LENGTH_TOLERANCE_FRAMES` frames apart from its phones (an aligner ends at
    the audio's end, a video at its last frame; training accepts that): each frame of the reference
    takes the synthesized frame at its time, the first or last beyond the synthesis's ends.
    """
    pred = est.predict(alignment, reference.fps, rig=rig)
    at = np.rint((reference.times - pred.start) * reference.fps).astype(np.int64)
    beyond = max(-at.min(), at.max() - (pred.n_frames - 1), 0)
    if beyond > LENGTH_TOLERANCE_FRAMES:
        raise DamError(f"the reference's frames reach {beyond} frames beyond the phones' "
                       f"{pred.start:.3f}-{pred.start + (pred.n_frames - 1) / pred.fps:.3f} s, more than "
                       f"{LENGTH_TOLERANCE_FRAMES:g}; are they the same take?")
    if pred.n_frames == reference.n_frames and not at[0]:
        return pred
    return Curves(pred.values[np.clip(at, 0, pred.n_frames - 1)], pred.controls, reference.fps, reference.start)


def _split_pairs(pairs, what: str):
    pairs = list(pairs)
    if not pairs:
        raise DamError(f"{what} is empty: it needs (Alignment, Curves) pairs")
    try:
        alignments, curves = zip(*pairs)
    except (TypeError, ValueError):
        raise DamError(f"{what} must hold (Alignment, Curves) pairs") from None
    return list(alignments), list(curves)


@dataclass
class Comparison:
    """Fitted methods and their scores on the test takes.

    Attributes
    ----------
    estimators : {method: fitted estimator}
    scores : {method: Scores}
    predictions : {method: [Curves per test take]}
    fit_seconds : {method: CPU seconds to fit}
    truth : Scores of the truth against itself (its closure rate is the reachable one)
    test : list of (Alignment, Curves), the test takes
    """

    estimators: dict
    scores: dict
    predictions: dict
    fit_seconds: dict
    truth: Scores
    test: list = field(repr=False)

    def reference(self) -> str:
        """The method the others are measured against: the DAM, or the first without one."""
        return "dam" if "dam" in self.scores else next(iter(self.scores))

    def against(self, *, n_resamples: int = RESAMPLES, seed: int = 0) -> dict:
        """Each other method's mean NRMSE relative to :meth:`reference`'s, minus 1 (above 0: worse),
        and the 95% interval of that over ``n_resamples`` resamples of the test takes with
        replacement, every method on the same ones (a paired bootstrap,
        :func:`dam.evaluate.metrics.resampled_nrmse`; resamples without an NRMSE, e.g. of takes
        without speech only, left out).

        Returns
        -------
        {method: (change, low, high)}, empty with one method; NaN where undefined (``low`` and
        ``high`` with fewer than :data:`MIN_INTERVAL_TAKES` test takes)
        """
        ref = self.reference()
        if len(self.scores) < 2:
            return {}
        alignments, truths = zip(*self.test)
        n_draws = n_resamples if len(truths) >= MIN_INTERVAL_TAKES else 0
        W = np.ones((1, len(truths)))
        if n_draws:
            W = np.vstack([W, bootstrap_weights(len(truths), n_draws, seed)])
        e = resampled_nrmse(truths, self.predictions, alignments, W)
        out = {}
        for m in self.scores:
            if m != ref:
                change = e[m] / e[ref] - 1
                drawn = change[1:][np.isfinite(change[1:])]
                low, high = np.percentile(drawn, (2.5, 97.5)) if len(drawn) else (np.nan, np.nan)
                out[m] = (float(change[0]), float(low), float(high))
        return out

    def table(self) -> str:
        """:func:`format_table`, then each method against the reference with its interval."""
        lines = [format_table(self.scores, self.truth, self.fit_seconds)]
        against = self.against()
        if against:
            n = len(self.test)
            lines.append(f"NRMSE against {_TITLES.get(self.reference(), self.reference())}'s, " + (
                f"95% interval over resamples of the {n} test takes:" if n >= MIN_INTERVAL_TAKES else
                f"no interval with {n} test take{'s' if n > 1 else ''}:"))

            def pct(v):
                return f"{v:+.1%}" if np.isfinite(v) else "-"

            lines += [f"  {_TITLES.get(m, m):<15}{pct(c):>8}" + (f"  ({pct(lo)} .. {pct(hi)})" if np.isfinite(lo)
                                                                  else "") for m, (c, lo, hi) in against.items()]
        return "\n".join(lines)

    def as_dict(self) -> dict:
        against = {m: {"change": _num(c), "interval": [_num(lo), _num(hi)]}
                   for m, (c, lo, hi) in self.against().items()}
        return {"methods": {m: {**s.as_dict(), "fit_seconds": round(self.fit_seconds[m], 3)}
                            for m, s in self.scores.items()},
                "truth_closure_rate": self.truth.closure_rate, "n_test_takes": len(self.test),
                "against": {"reference": self.reference(), "resamples": RESAMPLES, "methods": against}}

    def plot(self, path: str | os.PathLike, *, take: int = 0, control: str = "jawOpen", methods=None) -> None:
        """The paper's Figure 4 for test take ``take``: ``control`` of the truth and each method
        (default all)."""
        from dam.show.plots import plot_comparison

        alignment, truth = self.test[take]
        words = " ".join(w.label for w in alignment.words)
        chosen = list(self.predictions) if methods is None else list(methods)
        plot_comparison(truth, {m: self.predictions[m][take] for m in chosen}, alignment, path, control=control,
                        title=f"held-out take {take}: {words}" if words else f"held-out take {take}")


def format_table(scores: Mapping[str, Scores], truth: Scores | None = None, fit_seconds: Mapping | None = None) -> str:
    """A plain-text table: mean NRMSE, correlation, peak error and closure rate per method."""
    head = f"{'method':<15}{'NRMSE':>8}{'corr':>8}{'peak err':>10}{'closure':>9}{'fit s':>8}"
    lines = [head, "-" * len(head)]

    def fmt(v, spec, unit=""):
        """``v`` in its column (``spec``'s width), or a dash there where it is missing."""
        if v is not None and np.isfinite(v):
            return format(v, spec) + unit
        return "-".rjust(len(format(0.0, spec))) + " " * len(unit)

    for m, s in scores.items():
        mean = s.mean()
        rate = None if mean["closure_rate"] is None else 100 * mean["closure_rate"]
        secs = None if fit_seconds is None else fit_seconds.get(m)
        lines.append(f"{_TITLES.get(m, m):<15}{fmt(mean['nrmse'], '8.3f')}{fmt(mean['correlation'], '8.3f')}"
                     f"{fmt(mean['peak_error'], '10.4f')}{fmt(rate, '8.1f', '%')}{fmt(secs, '8.1f')}")
    if truth is not None and truth.closure_rate is not None:
        lines.append(f"{'(truth)':<15}{'':>8}{'':>8}{'':>10}{100 * truth.closure_rate:8.1f}%")
    return "\n".join(lines)


def _fit(est, alignments, curves, progress: bool = False):
    """``est`` fitted, and the CPU seconds its fit took in this process."""
    t0 = time.process_time()
    est.fit(alignments, curves, progress=progress)
    return est, time.process_time() - t0


def compare(train: Sequence, test: Sequence, *, methods=None, rig=None, truth: Sequence | None = None,
            progress: bool = False, n_jobs: int | None = None) -> Comparison:
    """Fit every method on ``train`` and score it on ``test``.

    Parameters
    ----------
    train, test : sequences of (Alignment, crossmap.Curves)
    methods : sequence of method names, or {name: unfitted estimator}; default all of :data:`METHODS`
        with their default parameters.
    rig : crossmap.Rig, optional
        The character, for the closure rate (and to clip the synthesized curves to its ranges).
    truth : sequence of (Alignment, crossmap.Curves), optional
        What to score against, one per test take (default ``test`` itself): e.g. the ground truth
        and the true phones, while ``test`` holds what a user measured and aligned.
    progress : bool
        Progress bars while fitting (of the methods fitted in this process).
    n_jobs : int, optional
        Above 1, the other methods are fitted in another process while the DAM (or the first
        method, without one; its refits and its controls' EM take ``n_jobs`` processes of their
        own when it is given ``n_jobs``) fits here: the same models as one after the other. The
        process is a fresh interpreter, so a script that calls this needs the
        ``if __name__ == "__main__":`` guard.

    Returns
    -------
    Comparison
    """
    if n_jobs is not None and not (isinstance(n_jobs, (int, np.integer)) and n_jobs >= 1):
        raise DamError(f"n_jobs must be a count of processes >= 1, got {n_jobs!r}")
    tr_a, tr_c = _split_pairs(train, "train")
    te_a, te_c = _split_pairs(test, "test")
    sc_a, sc_c = (te_a, te_c) if truth is None else _split_pairs(truth, "truth")
    if len(sc_c) != len(te_c):
        raise DamError(f"truth has {len(sc_c)} takes but test has {len(te_c)}; it needs one per test take")
    if methods is None:
        methods = {m: cls() for m, cls in METHODS.items()}
    elif not isinstance(methods, Mapping):
        unknown = [m for m in methods if m not in METHODS]
        if unknown:
            raise DamError(f"unknown methods {', '.join(unknown)}; known: {', '.join(METHODS)}")
        methods = {m: METHODS[m]() for m in methods}
    names = list(methods)
    if (n_jobs or 1) > 1 and len(names) > 1:
        import multiprocessing
        from concurrent.futures import ProcessPoolExecutor

        here = next((n for n in names if isinstance(methods[n], DAM)), names[0])
        fitted = {}
        # a fresh interpreter (spawn): forking a process that runs threads (progress bars) is unsafe
        with ProcessPoolExecutor(1, mp_context=multiprocessing.get_context("spawn")) as pool:
            rest = {n: pool.submit(_fit, clone(methods[n]), tr_a, tr_c) for n in names if n != here}
            try:
                fitted[here] = _fit(clone(methods[here]), tr_a, tr_c, progress)
            except BaseException:
                pool.shutdown(cancel_futures=True)
                raise
            fitted.update({n: f.result() for n, f in rest.items()})
    else:
        fitted = {n: _fit(clone(methods[n]), tr_a, tr_c, progress) for n in names}
    estimators, scores, predictions, seconds = {}, {}, {}, {}
    for name in names:
        est, seconds[name] = fitted[name]
        pred = [predict_frames(est, a, c, rig=rig) for a, c in zip(te_a, sc_c)]
        estimators[name], predictions[name] = est, pred
        scores[name] = score(sc_c, pred, sc_a, rig=rig)
    reference = score(sc_c, sc_c, sc_a, rig=rig)
    return Comparison(estimators, scores, predictions, seconds, reference, list(zip(sc_a, sc_c)))


def cross_validate(estimator, pairs: Sequence, *, n_splits: int = 4, rig=None, random_state: int = 0,
                   progress: bool = False) -> dict:
    """K-fold cross-validation over takes (use the training split only).

    Returns
    -------
    {"nrmse", "correlation", "peak_error", "closure_rate"}: the mean over folds of each fold's
    control-averaged score, and "folds": the per-fold values.
    """
    alignments, curves = _split_pairs(pairs, "pairs")
    n = len(curves)
    if not 2 <= n_splits <= n:
        raise DamError(f"n_splits must be between 2 and the number of takes ({n}), got {n_splits}")
    order = np.random.default_rng(random_state).permutation(n)
    folds = []
    for f in range(n_splits):
        held = set(order[f::n_splits].tolist())
        fit_i = [i for i in range(n) if i not in held]
        est = clone(estimator).fit([alignments[i] for i in fit_i], [curves[i] for i in fit_i], progress=progress)
        val = sorted(held)
        pred = [predict_frames(est, alignments[i], curves[i], rig=rig) for i in val]
        folds.append(score([curves[i] for i in val], pred, [alignments[i] for i in val], rig=rig).mean())
    out = {k: (float(np.mean([f[k] for f in folds])) if all(f[k] is not None for f in folds) else None)
           for k in folds[0]}
    out["folds"] = folds
    return out
