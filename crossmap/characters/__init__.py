"""The characters: procedural heads with real lips and blend shapes, and the committed ones.

:mod:`~crossmap.characters.heads` (proportions, the head surface and mesh, the 40 marker sites
every character carries), :mod:`~crossmap.characters.shapes` (blend shapes authored with libigl),
:mod:`~crossmap.characters.library` (build them, or load the committed ``meshes/``) and
:mod:`~crossmap.characters.ictface` (ICT-FaceKit's realistic face as the committed ``meshes/ict``).
"""

from crossmap.characters.heads import (BASE_SHAPES, CHARACTERS, EXTRA_SHAPES, HEAD_RIGID_MARKERS, MARKER_SET,
                                       CharacterSpec)
from crossmap.characters.library import build_all, build_character, committed_meshes, load_character
from crossmap.characters.shapes import SHAPES

__all__ = ["CharacterSpec", "CHARACTERS", "SHAPES", "BASE_SHAPES", "EXTRA_SHAPES", "MARKER_SET",
           "HEAD_RIGID_MARKERS", "build_character", "build_all", "committed_meshes", "load_character"]
