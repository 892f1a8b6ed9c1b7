"""crossmap: facial capture to a character's blend-shape control curves.

The pipeline: read capture (:mod:`crossmap.io`), stabilize the head, put markers in
correspondence with a :class:`Rig`, and solve bounded regularized least squares for the controls.
"""

from crossmap.core.capture import Capture
from crossmap.core.curves import Curves
from crossmap.errors import CaptureError, CrossmapError, FormatError, RigError
from crossmap.io import available_formats, load, load_rig, save
from crossmap.core.rig import Rig, Sites

__all__ = ["Rig", "Sites", "Capture", "Curves", "load", "load_rig", "save", "available_formats",
           "CrossmapError", "FormatError", "RigError", "CaptureError"]
__version__ = "0.1.0"
