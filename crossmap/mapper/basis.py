"""What every route learns: the basis of the solve, and the head frame its displacements are
measured in.

A route (:mod:`crossmap.mapper.geometric`, :mod:`~crossmap.mapper.keyface`,
:mod:`~crossmap.mapper.trained`) turns its training data into one :class:`Basis`;
:class:`crossmap.mapper.CrossMapper` keeps its fields as learned attributes and applies it to
new takes the same way whatever the route: stabilize on ``rigid`` against ``reference``, take
displacements from ``neutral``, map them by ``scales`` and ``rotation`` less ``offset``, solve
``A w ≈ y`` for the ``solved`` controls.
"""

from __future__ import annotations

import warnings
from dataclasses import dataclass, replace

import numpy as np

from crossmap.errors import CaptureError

__all__ = ["Basis", "UNSEEN_CONTROL", "actor_space", "drop_unseen"]

#: A control whose deltas at the mapper's markers are below this fraction of the largest
#: control's (Frobenius norms over the markers) is not solved.
UNSEEN_CONTROL = 0.01


@dataclass(frozen=True, eq=False)
class Basis:
    """A route's learned basis.

    Attributes
    ----------
    labels : tuple of str, n_markers
        The markers, in column order.
    rigid : (n_rigid,) int64
        Positions in ``labels`` of the head-rigid markers.
    reference : (n_markers, 3) float64
        The head frame: positions the rigid markers are fitted to (rig units).
    neutral : (n_markers, 3) float64
        Positions displacements are measured from, in that head frame.
    rotation : (3, 3) float64
        Displacements in the head frame -> the basis' space.
    scales : (n_markers,) float64
        Per-marker scale of that map.
    offset : (n_markers, 3) float64
        Subtracted after the map (the trained route's forward-model intercept).
    A : (3·n_markers, n_solved) float64
        The basis, marker-major rows.
    solved : (n_solved,) int64
        Indices of the rig controls the columns of ``A`` are.
    base : (n_markers, 3) float64
        Where displacements start in the basis' space, to draw markers.
    space : {"character", "actor"}
    face : {"same", "other"}
    method : str
        How markers were put in correspondence (``labels``, ``vertices``, ``closest``, ``keys``,
        ``training``).
    """

    labels: tuple
    rigid: np.ndarray
    reference: np.ndarray
    neutral: np.ndarray
    rotation: np.ndarray
    scales: np.ndarray
    offset: np.ndarray
    A: np.ndarray
    solved: np.ndarray
    base: np.ndarray
    space: str
    face: str
    method: str


def actor_space(labels, keep, rigid, reference, neutral, A, offset, solved, method: str) -> Basis:
    """A basis solved in the actor's own space (key-face and trained routes): the markers ``keep``
    (positions in ``labels``) of the capture, its head frame, no transfer."""
    kept = np.flatnonzero(np.isin(keep, rigid))
    if len(kept) < 3:
        raise CaptureError("fewer than 3 head-rigid markers are left; stabilization needs 3")
    neutral = neutral[keep]
    return Basis(tuple(labels[i] for i in keep), kept, reference[keep], neutral, np.eye(3), np.ones(len(keep)),
                 offset, A, np.asarray(solved, dtype=np.int64), neutral + offset, "actor", "other", method)


def drop_unseen(basis: Basis, controls) -> Basis:
    """The basis without the controls that (almost) do not move its markers: a mouth capture says
    nothing about the brows, so they stay at their lower bound (one warning names them)."""
    norms = np.linalg.norm(basis.A, axis=0)
    seen = norms >= UNSEEN_CONTROL * norms.max(initial=0.0)
    if seen.all():
        return basis
    warnings.warn("controls that move the captured markers by less than "
                  f"{UNSEEN_CONTROL:.0%} of the most moving one stay at their lower bound: "
                  + ", ".join(controls[k] for k in basis.solved[~seen]), stacklevel=3)
    return replace(basis, A=basis.A[:, seen], solved=basis.solved[seen])
