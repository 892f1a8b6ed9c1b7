"""The records every stage passes.

:class:`~crossmap.core.rig.Rig` (neutral ``V``, faces ``F``, deltas ``B``, control names and
ranges, named regions, marker sites; also which of its parts are head-rigid),
:class:`~crossmap.core.capture.Capture` (marker tracks ``X (n_frames, n_markers, 3)``, NaN
gaps) and :class:`~crossmap.core.curves.Curves` (control weights ``w (n_frames, n_controls)``),
the last two sharing the time line of :class:`~crossmap.core.sampled.Sampled`. They check their
own arrays and know nothing of files (:mod:`crossmap.io`) or of each other's stages.
"""

from crossmap.core.capture import Capture
from crossmap.core.curves import Curves
from crossmap.core.rig import Rig, Sites

__all__ = ["Rig", "Sites", "Capture", "Curves"]
