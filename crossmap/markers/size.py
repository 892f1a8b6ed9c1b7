"""The size check that catches unit slips: a capture 10x or 1000x off the rig it corresponds to.

A capture whose header says millimetres but holds centimetres (or a rig exported in metres) is
off the rig's size by a factor of 10 or more, while faces differ by well under 2x; the error
says which units would fit.
"""

from __future__ import annotations

import numpy as np

from crossmap.errors import CaptureError
from crossmap.core.capture import fullest_frame
from crossmap.validation import UNITS as UNIT_SCALE, convert_units

__all__ = ["UNIT_TOLERANCE", "check_size", "check_capture_size"]


#: Largest accepted ratio between the capture's and the rig's size (either way); a unit slip
#: is a factor of 10 or more, while faces differ by well under 2x.
UNIT_TOLERANCE = 10 ** 0.5


# -- units, the top-level entry and displacement transfer ----------------------------------------
def _spread(X: np.ndarray) -> float:
    return float(np.sqrt(((X - X.mean(axis=0)) ** 2).sum(axis=1).mean()))


def check_size(points, rig_points, units: str, rig_units: str, *, what: str = "the capture's neutral") -> float:
    """Check that corresponding point sets have about the same size; return the ratio.

    Parameters
    ----------
    points : (n, 3) float
        Capture points already converted to the rig's units (rows with NaN are ignored).
    rig_points : (n, 3) float
        Their corresponding rig points.
    units, rig_units : str
        The capture's (header) units and the rig's, for the message.

    Returns
    -------
    float : spread(points) / spread(rig_points), the RMS distances to the centroid.

    Raises
    ------
    CaptureError
        The ratio is beyond ``UNIT_TOLERANCE`` either way. The message gives both sizes in
        both units and the capture unit that would fit.
    """
    P, Q = np.asarray(points, dtype=np.float64), np.asarray(rig_points, dtype=np.float64)
    ok = np.isfinite(P).all(axis=1) & np.isfinite(Q).all(axis=1)
    if ok.sum() < 2:
        raise CaptureError(f"{what} has {int(ok.sum())} usable corresponding points; the size check needs 2")
    sp, sq = _spread(P[ok]), _spread(Q[ok])
    if sq <= 0:
        raise CaptureError(f"the {int(ok.sum())} corresponding rig points coincide; cannot compare sizes")
    ratio = sp / sq
    if 1 / UNIT_TOLERANCE <= ratio <= UNIT_TOLERANCE:
        return ratio
    fits = min(UNIT_SCALE, key=lambda u: abs(np.log(ratio * UNIT_SCALE[u] / UNIT_SCALE[units])))
    factor = ratio if ratio > 1 else 1 / ratio
    hint = (f"; its points look like {fits!r} (give --units {fits}, units={fits!r})" if fits != units and
            1 / UNIT_TOLERANCE <= ratio * UNIT_SCALE[fits] / UNIT_SCALE[units] <= UNIT_TOLERANCE else "")
    size = f"{float(convert_units(sp, rig_units, units)):.4g} {units}"
    if units != rig_units:
        size += f" = {sp:.4g} {rig_units}"
    times = f"{factor:,.0f}x" if factor >= 10 else f"{factor:.2g}x"
    raise CaptureError(f"{what} spreads {size}, but the rig points it corresponds to spread {sq:.4g} "
                       f"{rig_units}: {times} too {'large' if ratio > 1 else 'small'} for the header's "
                       f"units ({units!r}){hint}")


def check_capture_size(X, reference, units: str, rig_units: str) -> None:
    """Raise :class:`CaptureError` when a take's fullest frame (``X`` already converted to
    ``rig_units``) is 10x or 1000x off the size of the ``reference`` it will be compared with."""
    check_size(X[fullest_frame(X)], reference, units, rig_units, what="the capture")
