"""pytest fixtures over the shared helpers of :mod:`fixtures` (small rigs, the ICT-FaceKit rig, a
short take of tilly, the figures a test saves), and the hypothesis profile."""

from __future__ import annotations

import os

import numpy as np
import pytest
from hypothesis import settings

import crossmap

from fixtures import ICT, MESHES, grid_rig

# The suite runs the same hypothesis examples every time, so it cannot pass or fail by chance (a
# red build is reproducible; CI may not set CI=1); HYPOTHESIS_EXPLORE=1 draws new ones, as a
# local run that hunts for bugs should (one found a ragged range in a rig.json: test_rig.py).
settings.register_profile("ci", derandomize=True, print_blob=True)
if not os.environ.get("HYPOTHESIS_EXPLORE"):
    settings.load_profile("ci")

#: The files whose tests take longest, slowest first (a demo run and headless Chromium, the CLI's
#: training runs, notebooks, fresh interpreters; `pytest -n 0 --durations=0`, benchmarks/RESULTS.md).
#: `make test` hands whole files to its workers in collection order (--dist loadfile
#: --no-loadscope-reorder): these go first, so the workers finish together instead of one starting a
#: minute-long file as the other runs out of work.
SLOWEST_FILES = ("test_demo.py", "test_cli_lipsync.py", "test_notebooks.py", "test_layout.py", "test_cli_retarget.py",
                 "test_live_page.py", "test_aligner.py", "test_takes.py", "test_io_objdir.py", "test_mapper.py")


def pytest_collection_modifyitems(items):
    """The tests of :data:`SLOWEST_FILES` first, in that order; the others after them as collected
    (a file renamed drops out of the list and only runs later: keep the list up to date)."""
    rank = {name: i for i, name in enumerate(SLOWEST_FILES)}
    items.sort(key=lambda item: rank.get(item.path.name, len(SLOWEST_FILES)))   # stable: files stay whole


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


@pytest.fixture(scope="session")
def short_take(tmp_path_factory):
    """A 60-frame take (1 s at 60 fps) of tilly's own marker sites moved by smooth random
    weights inside her ranges, with a little noise: labelled as the rig's sites."""
    rig = crossmap.load(MESHES / "tilly")
    rng = np.random.default_rng(19)
    t = np.linspace(0, 1, 60)[:, None]
    lo, hi = rig.ranges[:, 0], rig.ranges[:, 1]
    w = lo + (hi - lo) * 0.5 * (1 + np.sin(2 * np.pi * (t * rng.uniform(0.5, 2, rig.n_controls)
                                                          + rng.uniform(0, 1, rig.n_controls))))
    w *= rng.uniform(0, 0.6, rig.n_controls)
    X = rig.site_positions(w) + rng.normal(0, 1e-3 * rig.diagonal, (60, len(rig.sites), 3))
    path = tmp_path_factory.mktemp("first") / "short.c3d"
    crossmap.save(crossmap.Capture(X, rig.sites.labels, 60.0, rig.units), path)
    return path
