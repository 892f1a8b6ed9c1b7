"""Which capture marker is which: the correspondence between a capture and a rig, made once.

:func:`~crossmap.markers.correspond.correspond` matches the capture's markers to the rig by one of
:mod:`~crossmap.markers.labels` (a label names a marker site; ``Subject:`` prefixes allowed),
:mod:`~crossmap.markers.vertices` (dense ``v<index>`` tracks) or :mod:`~crossmap.markers.closest`
(closest points on another topology), checks the size (:mod:`~crossmap.markers.size`: unit
slips), and returns one :class:`~crossmap.markers.embedding.Embedding` that every later stage
reads: the sites and their basis, which markers are head-rigid (for :mod:`crossmap.headframe`),
the similarity into the rig's space (for :mod:`~crossmap.markers.transfer`, actor → character).
Head stabilization needs to know the head-rigid markers, so correspondence comes first; the
similarity is fitted on the stabilized neutral afterwards.
Video trackers' landmarks (MediaPipe Face Mesh, OpenFace) meet a rig through the shipped tables
of :mod:`~crossmap.markers.trackers` (landmark -> marker site, their head-rigid landmarks).
"""

from crossmap.markers.correspond import correspond, head_rigid_labels, head_rigid_markers
from crossmap.markers.embedding import Embedding

__all__ = ["correspond", "Embedding", "head_rigid_labels", "head_rigid_markers"]
