"""The head's motion removed: a take brought into one fixed head frame.

:mod:`~crossmap.headframe.stabilize` fits every frame's head pose to the head-rigid markers
(robustly, :mod:`crossmap.maths.robust`); :mod:`~crossmap.headframe.take` runs it twice over a
take (a one-frame reference, then the take's median) and smooths the poses over time, giving the
stabilized positions every route of :mod:`crossmap.mapper` takes displacements from.
"""

from crossmap.headframe.stabilize import StabilizeDiagnostics, choose_reference, stabilize
from crossmap.headframe.take import Stabilized, stabilize_take

__all__ = ["stabilize", "choose_reference", "StabilizeDiagnostics", "Stabilized", "stabilize_take"]
