"""The correspondence record: capture markers embedded in a rig's surface.

An :class:`Embedding` gives, for every capture marker the solver uses, a face of the rig and
barycentric weights over that face's corners (the representation of :class:`crossmap.core.rig.Sites`),
so the rig's deltas at those points form the basis ``A (3·n_markers, n_controls)`` (marker-major
rows: x, y, z of marker 0, then marker 1, ...) and its neutral gives their rest positions. It is
computed once (:func:`crossmap.markers.correspond.correspond`) and handed on: it also says which
of its markers are head-rigid, for stabilization, and how capture space maps onto the rig's.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from crossmap.core.rig import Sites
from crossmap.errors import RigError
from crossmap.maths.rigid import Similarity

__all__ = ["Embedding", "embedding_basis", "embedding_neutral"]


# -- the embedding ------------------------------------------------------------------------------
def embedding_basis(rig, faces, bary) -> np.ndarray:
    """Rig deltas at embedded points: ``A (3·n, n_controls)``, marker-major rows.

    ``A[3i + d, k] = Σ_c bary[i, c] · B[k, F[faces[i], c], d]``.
    """
    faces, bary = _check_embedding(rig, faces, bary)
    A = np.einsum("nc,kncd->ndk", bary, rig.B[:, rig.F[faces]])
    return A.reshape(3 * len(faces), rig.n_controls)


def embedding_neutral(rig, faces, bary) -> np.ndarray:
    """(n, 3) embedded points on the rig's neutral."""
    faces, bary = _check_embedding(rig, faces, bary)
    return np.einsum("nc,ncd->nd", bary, rig.V[rig.F[faces]])


def _check_embedding(rig, faces, bary):
    faces, bary = np.asarray(faces, dtype=np.int64), np.asarray(bary, dtype=np.float64)
    if bary.shape != (len(faces), rig.F.shape[1]) or (len(faces) and (faces.min() < 0 or faces.max() >= len(rig.F))):
        raise RigError(f"the embedding does not fit this rig ({len(rig.F)} faces of {rig.F.shape[1]} "
                       f"corners): faces in [{faces.min(initial=0)}, {faces.max(initial=0)}], "
                       f"bary {bary.shape}; was it made for another rig?")
    return faces, bary


@dataclass(frozen=True)
class Embedding:
    """Capture markers embedded in a rig's surface.

    Attributes
    ----------
    markers : (n,) int64
        Capture marker (column) indices, in capture order.
    labels : tuple of str, length n
        Their capture labels.
    faces : (n,) int64
        Index into the rig's ``F``.
    bary : (n, F.shape[1]) float64
        Weights over the face's corners (non-negative, summing to 1).
    method : {"labels", "vertices", "closest"}
    similarity : Similarity or None
        Maps capture coordinates (in the capture's units) into the rig's space, fitted on the
        neutral (None from the bare matchers).
    residual : (n,) float64 or None
        Distance from each mapped neutral point to its site, rig units (NaN where the neutral
        lacks the marker). For ``"closest"`` it is the distance to the surface.
    unit_factor : float
        Capture units to rig units (``convert_units`` factor).
    rigid : (m,) int64
        Positions within the embedding of its head-rigid markers, which stabilization fits the
        head to (empty from the bare matchers).
    """

    markers: np.ndarray
    labels: tuple
    faces: np.ndarray
    bary: np.ndarray
    method: str
    similarity: Similarity | None = None
    residual: np.ndarray | None = None
    unit_factor: float = 1.0
    rigid: np.ndarray = field(default_factory=lambda: np.zeros(0, dtype=np.int64))

    def __len__(self) -> int:
        return len(self.markers)

    @property
    def rigid_labels(self) -> tuple[str, ...]:
        """Labels of the head-rigid markers."""
        return tuple(self.labels[i] for i in self.rigid)

    @property
    def sites(self) -> Sites:
        """The embedding as rig marker sites (labels = capture labels)."""
        return Sites(self.labels, self.faces, self.bary)

    def basis(self, rig) -> np.ndarray:
        """``A (3·n, n_controls)``: see :func:`embedding_basis`."""
        return embedding_basis(rig, self.faces, self.bary)

    def neutral(self, rig) -> np.ndarray:
        """(n, 3) rest positions on ``rig``: see :func:`embedding_neutral`."""
        return embedding_neutral(rig, self.faces, self.bary)
