"""crossmap: facial capture to a character's blend-shape control curves.

The tree is the pipeline, each folder a stage, each module one concern::

    core/        the records every stage passes: Rig (V, F, B, controls, regions, sites),
                 Capture (X with NaN gaps), Curves (w over time)
    io/          one reader/writer module per file format behind one registry (load, save)
    markers/     which capture marker is which: labels, dense v<index> tracks or closest points,
                 embedded on the rig once (an Embedding: sites, head-rigid markers, similarity);
                 video trackers' landmarks through their shipped tables (trackers.py)
    headframe/   the head's motion removed: robust per-frame poses, a take in one head frame
    mapper/      the routes to a basis (geometric, key-face, trained) and the CrossMapper
                 estimator that applies any of them; its file
    solve/       the one bounded regularized least-squares core (per frame, whole take, GCV),
                 and a Gaussian prior over control combinations as extra rows of it (prior.py)
    retarget/    files in, files out: a take's retarget job, its report
    maths/       shared numerical pieces below the stages: rigid and similarity transforms,
                 robust fits, head poses, penalized smoothing and its roughness bands
    characters/  the procedural characters and the committed ones (meshes/)
    viz/         off-screen pictures and movies with sound: renders, the light kit and
                 materials, soundtracks, curve plot styles
    batch.py     many takes, here or on dask
    track.py     a video through MediaPipe Face Mesh, run in its own tool environment by
                 mediapipe_worker.py, into a landmark track; its audio for dam align
    data/        package data: the trackers' landmark tables, the default control prior
    examples.py  example captures with known truth, for notebooks and tests
    cli.py       the ``crossmap`` command, thin over the library (cli_options.py: options shared with ``dam``)

Layering: ``core`` and ``maths`` import nothing above them, ``io`` only ``core``, every stage only
the stages before it; nothing in ``crossmap`` imports ``dam``. Modules of upper layers (and other
packages: dam's model files) make their NPZ kinds readable by entry points
(:data:`crossmap.io.npz.KIND_MODULES`), never by a name written into ``io``.

Vocabulary: *controls* are the rig's sliders (``rig.controls``, ``curves.controls``: control names);
*weights* ``w`` are their values; a *key face* is a pose the actor performs for the key-face
route, a *keyframe* a key of an exported animation curve.
"""

from crossmap.characters import load_character
from crossmap.core.capture import Capture
from crossmap.core.curves import Curves
from crossmap.core.rig import Rig, Sites
from crossmap.errors import CaptureError, CrossmapError, CurvesError, FormatError, RigError
from crossmap.io import available_formats, load, load_rig, save
from crossmap.io.keys import KeyFaces, read_keys

__all__ = ["Rig", "Sites", "Capture", "Curves", "KeyFaces", "read_keys", "load", "load_rig", "save",
           "available_formats", "load_character", "CrossMapper", "Retarget", "load_mapper", "write_report", "examples",
           "relabel", "read_label_map",
           "CrossmapError", "FormatError", "RigError", "CaptureError", "CurvesError"]
__version__ = "0.1.0"

#: loaded on first use: the estimator brings scikit-learn, which a command that only reads and
#: writes files does not need
_LAZY = {"CrossMapper": "crossmap.mapper", "Retarget": "crossmap.mapper", "load_mapper": "crossmap.mapper",
         "write_report": "crossmap.retarget.report", "examples": None,
         "relabel": "crossmap.markers.labelmap", "read_label_map": "crossmap.markers.labelmap"}


def __getattr__(name):
    if name in _LAZY:
        import importlib

        if _LAZY[name] is None:
            return importlib.import_module(f"crossmap.{name}")
        return getattr(importlib.import_module(_LAZY[name]), name)
    raise AttributeError(f"module 'crossmap' has no attribute {name!r}")
