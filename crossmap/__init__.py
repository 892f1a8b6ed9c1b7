"""crossmap: facial capture to a character's blend-shape control curves.

The pipeline: read capture (:mod:`crossmap.io`), stabilize the head, put markers in
correspondence with a :class:`Rig`, and solve bounded regularized least squares for the controls.
"""

from .capture import Capture
from .curves import Curves
from .errors import CaptureError, CrossmapError, FormatError, RigError
from .io import available_formats, load, load_rig, save
from .rig import Rig, Sites

__all__ = ["Rig", "Sites", "Capture", "Curves", "load", "load_rig", "save", "available_formats",
           "CrossmapError", "FormatError", "RigError", "CaptureError"]
__version__ = "0.1.0"
