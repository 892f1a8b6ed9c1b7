"""pytest fixtures over the shared helpers of :mod:`fixtures` (small rigs, the ICT-FaceKit rig, the
figures a test saves), and the hypothesis profile."""

from __future__ import annotations

import os

import numpy as np
import pytest
from hypothesis import settings

from fixtures import ICT, grid_rig

# CI runs the same hypothesis examples every time (a red build is reproducible); local runs explore.
settings.register_profile("ci", derandomize=True, print_blob=True)
if os.environ.get("CI"):
    settings.load_profile("ci")


@pytest.fixture
def rig():
    return grid_rig()


@pytest.fixture
def quad_rig():
    return grid_rig(quads=True)


@pytest.fixture(scope="session")
def ict():
    """The ICT-FaceKit rig, its lower-face vertices (chin, jaw, mouth, lower cheeks) and its 68
    landmark vertices; skips when ../shared is absent."""
    import json

    import crossmap

    if not (ICT / "manifest.json").is_file():
        pytest.skip(f"ICT-FaceKit rig not found at {ICT}")
    rig = crossmap.load(ICT)
    manifest = json.loads((ICT / "manifest.json").read_text())
    face = np.arange(manifest["regions"]["face"][0], manifest["regions"]["face"][1] + 1)
    lower = face[rig.V[face, 1] < np.percentile(rig.V[face, 1], 45)]
    return rig, lower, np.asarray(manifest["landmarks_68"])


@pytest.fixture
def saved_figures(monkeypatch):
    """Every matplotlib Figure saved while the test runs (Figure.savefig still writes)."""
    from matplotlib.figure import Figure

    figures, save = [], Figure.savefig

    def recording(self, *args, **kwargs):
        figures.append(self)
        return save(self, *args, **kwargs)

    monkeypatch.setattr(Figure, "savefig", recording)
    return figures
