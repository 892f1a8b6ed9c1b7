import numpy as np
import pytest

from crossmap.core.capture import Capture, convert_units
from crossmap.core.curves import Curves
from crossmap.errors import CaptureError, CrossmapError


def test_capture_rejects_bad_input():
    X = np.zeros((5, 2, 3))
    with pytest.raises(CaptureError, match=r"points must be \(n_frames, n_markers, 3\)"):
        Capture(np.zeros((5, 2)), ["a", "b"], 60)
    with pytest.raises(CaptureError, match="marker labels has 1 entries but the data has 2"):
        Capture(X, ["a"], 60)
    with pytest.raises(CaptureError, match="duplicate marker labels: a"):
        Capture(X, ["a", "a"], 60)
    with pytest.raises(CaptureError, match="fps must be"):
        Capture(X, ["a", "b"], 0)
    with pytest.raises(CaptureError, match="units"):
        Capture(X, ["a", "b"], 60, units="inch")
    bad = X.copy()
    bad[0, 0, 0] = np.inf
    with pytest.raises(CaptureError, match="infinite"):
        Capture(bad, ["a", "b"], 60)


def test_partial_nan_is_a_whole_gap_and_units_convert():
    X = np.ones((3, 2, 3))
    X[1, 0, 2] = np.nan
    c = Capture(X, ["a", "b"], 100, "cm")
    assert np.isnan(c.points[1, 0]).all() and c.visible.sum() == 5
    assert np.allclose(c.to_units("mm").points[0], 10.0)
    assert convert_units(1.0, "m", "mm") == 1000.0
    assert c.select(["b"]).labels == ("b",)
    with pytest.raises(CaptureError, match="capture lacks markers: z"):
        c.select(["z"])


def test_curves_rejects_bad_input_and_resamples():
    with pytest.raises(CrossmapError, match="control names has 1 entries but the data has 2"):
        Curves(np.zeros((4, 2)), ["a"], 30)
    with pytest.raises(CrossmapError, match="NaN"):
        Curves(np.full((2, 1), np.nan), ["a"], 30)
    c = Curves(np.column_stack([np.linspace(0, 1, 31)]), ["a"], 30)
    r = c.resample(60)
    assert r.n_frames == 62 and r.fps == 60
    np.testing.assert_allclose(r["a"][:61:2], c["a"][:31], atol=1e-12)
    assert c.slice(0.5, 1.0).n_frames == 15
