"""Reading a corpus folder back: its manifest, its key faces and, per take, capture, curves and phones.

A corpus folder (``dam corpus`` writes one; a studio can assemble one from retargeted captures)::

    manifest.json          {"train": [ids], "test": [ids], ...}   (only train and test required)
    keys.json, keys.c3d    optional key faces (crossmap.io.keys)
    takes/<id>.c3d         capture (.c3d, .trc or .npz)
    takes/<id>.TextGrid    phones (and words); another suffix can be chosen, e.g. .aligned.TextGrid
    takes/<id><suffix>     control curves, e.g. .truth.csv (ground truth) or .retarget.csv

``fps`` and ``controls`` are checked against the files when the manifest has them; a
``format_version`` newer than this reader is refused. Where the capture lost the face, the curves
retargeted from it are a bridged guess: a manifest's ``"measured": {"curves": suffix}`` names those
curves and its entry per take in ``"takes"`` may list the frames, ``"lost_frames": [[first, last],
...]`` (``dam corpus --channel`` writes both), and :meth:`Corpus.pairs` can give them as NaN gaps,
which the estimators leave out of training. So can it the values a curves CSV leaves empty (or
writes ``nan``), where a user's tracker export lost the face: gaps in just those cells (read for
anything else, such curves are refused: a reference to score against must be whole). Files are
read when asked for, so opening a large corpus is cheap; every error names the file at fault.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from crossmap.core.capture import Capture
from crossmap.core.curves import Curves
from crossmap.errors import FileAccessError, FormatError
from crossmap.io import load_as
from crossmap.io.curves_csv import is_curves_csv, load_curves_csv_with_gaps
from crossmap.io.keys import KeyFaces, read_keys
from crossmap.progress import track
from crossmap.validation import read_json_object

from dam.phones.alignment import Alignment, read_textgrid
from dam.errors import DamError

__all__ = ["Corpus", "CorpusTake", "read_corpus", "CORPUS_FORMAT", "CORPUS_VERSION", "CAPTURE_SUFFIXES"]

CORPUS_FORMAT = "dam-corpus"
CORPUS_VERSION = 1
CAPTURE_SUFFIXES = (".c3d", ".trc", ".npz")
#: What a take may be asked to have: its capture, its curves (for the chosen suffix), its phones.
PARTS = ("capture", "curves", "alignment")


@dataclass(frozen=True)
class CorpusTake:
    """One take of a corpus; its files are read when its properties are asked for."""

    id: str
    split: str
    folder: Path
    curves_suffix: str = ".truth.csv"
    fps: float | None = None
    controls: tuple[str, ...] | None = None
    textgrid_suffix: str = ".TextGrid"
    #: (first, last) frame runs where these curves are a guess (the capture lost the face)
    lost: tuple[tuple[int, int], ...] = ()

    def path(self, suffix: str) -> Path:
        return self.folder / f"{self.id}{suffix}"

    @property
    def capture_path(self) -> Path | None:
        return next((p for p in map(self.path, CAPTURE_SUFFIXES) if p.exists()), None)

    @property
    def capture(self) -> Capture:
        path = self.capture_path
        if path is None:
            raise FormatError(self.path(".c3d"), f"take {self.id} has no capture "
                                                 f"({' / '.join(CAPTURE_SUFFIXES)})")
        capture = load_as(path, Capture)
        self._check_fps(path, capture.fps)
        return capture

    @property
    def curves(self) -> Curves:
        return self.read_curves()[0]

    def read_curves(self, *, gaps: bool = False) -> tuple[Curves, np.ndarray]:
        """The take's curves and ``(n_frames, n_controls)`` bool, the values missing from their file.

        A curves CSV may leave a value empty (or ``nan``) where a tracker lost the face. With
        ``gaps`` (for training, which leaves them out) they are bridged linearly in the curves
        (:func:`crossmap.io.curves_csv.load_curves_csv_with_gaps`); without, such a file is
        refused, as curves to score against or to export must be whole.
        """
        path = self.path(self.curves_suffix)
        if gaps and path.suffix.lower() == ".csv" and path.is_file() and is_curves_csv(path):
            curves, missing = load_curves_csv_with_gaps(path)
        else:
            curves = load_as(path, Curves)
            missing = np.zeros(curves.values.shape, bool)
        self._check_fps(path, curves.fps)
        if self.controls is not None and curves.controls != self.controls:
            raise FormatError(path, f"controls {', '.join(curves.controls)} differ from the manifest's "
                                    f"{', '.join(self.controls)}")
        return curves, missing

    @property
    def alignment(self) -> Alignment:
        return read_textgrid(self.path(self.textgrid_suffix))

    def _check_fps(self, path: Path, fps: float) -> None:
        if self.fps is not None and abs(fps - self.fps) > 1e-6 * self.fps:
            raise FormatError(path, f"{fps:g} fps, but the manifest says {self.fps:g}")


@dataclass(frozen=True)
class Corpus:
    """A corpus folder: its split, its takes, and its key faces when it has them."""

    path: Path
    manifest: dict
    train: tuple[str, ...]
    test: tuple[str, ...]
    takes: dict[str, CorpusTake] = field(repr=False)
    fps: float | None = None
    controls: tuple[str, ...] | None = None

    def split(self, name: str) -> list[CorpusTake]:
        """The takes of split ``"train"`` or ``"test"``, in manifest order."""
        if name not in ("train", "test"):
            raise FormatError(self.path / "manifest.json", f"no split {name!r}; splits are train, test")
        return [self.takes[i] for i in getattr(self, name)]

    def pairs(self, name: str, *, progress: bool = False, gaps: bool = False) -> list[tuple[Alignment, Curves]]:
        """(phones, curves) of every take of split ``name``: the ``(X, y)`` the lip-sync estimators
        train on (``DAM().fit(*zip(*corpus.pairs("train", gaps=True)))``).

        Each pair is checked here (same controls as the first take, no infinite values, curves and phones
        spanning the same time), so an error names the take's files rather than a list index.
        ``gaps``: the frames where the capture lost the face (the module docstring) are NaN, gaps
        the estimators leave out of training (scores need every frame of their reference, so
        scoring asks for none).
        """
        from dam.checks import check_pair

        takes = self.split(name)
        if not takes:
            raise FormatError(self.path / "manifest.json", f"the {name} split is empty")
        out = []
        for take in track(takes, desc=f"reading {name} takes", enabled=progress):
            read, missing = take.read_curves(gaps=gaps)
            try:
                alignment, curves = check_pair(take.alignment, read, out[0][1].controls if out else None,
                                               f"with {take.id}{take.textgrid_suffix}")
            except DamError as e:
                raise FormatError(take.path(take.curves_suffix), str(e)) from None
            if gaps:
                # the gaps go in after check_pair's reordering: Curves are made without NaN
                missing = missing[:, [read.controls.index(c) for c in curves.controls]]
                if take.lost and take.lost[-1][1] >= curves.n_frames:
                    raise FormatError(self.path / "manifest.json", f"take {take.id}: lost_frames reach frame "
                                      f"{take.lost[-1][1]}, but {take.id}{take.curves_suffix} has {curves.n_frames} "
                                      f"frames")
                for first, last in take.lost:
                    missing[first:last + 1] = True
                if missing.any():
                    curves = Curves(curves.values, curves.controls, curves.fps, curves.start)
                    curves.values[missing] = np.nan
            out.append((alignment, curves))
        return out

    @property
    def keys_path(self) -> Path:
        return self.path / "keys.json"

    @property
    def keys(self) -> KeyFaces:
        """The key faces (``keys.json``); a corpus without one is an error naming the file."""
        return read_keys(self.keys_path)


def _lost_frames(path: Path, manifest: dict, curves: str) -> dict[str, tuple[tuple[int, int], ...]]:
    """{take id: its lost frame runs} when ``curves`` are the manifest's measured curves, else {}."""
    measured = manifest.get("measured")
    if not isinstance(measured, dict) or measured.get("curves") != curves:
        return {}
    out = {}
    for entry in manifest.get("takes", []):
        runs = entry.get("lost_frames", []) if isinstance(entry, dict) else None
        ok = isinstance(runs, list) and all(
            isinstance(r, list) and len(r) == 2 and all(isinstance(f, int) and f >= 0 for f in r) and r[0] <= r[1]
            for r in runs) and all(b[0] > a[1] for a, b in zip(runs, runs[1:]))
        if not ok:
            name = entry.get("id") if isinstance(entry, dict) else repr(entry)
            raise FormatError(path, f"take {name}: lost_frames must be increasing, disjoint [first, last] frame "
                              f"pairs, got {runs!r}")
        if runs:
            out[entry.get("id")] = tuple(map(tuple, runs))
    return out


def _ids(path: Path, manifest: dict, name: str) -> tuple[str, ...]:
    ids = manifest.get(name)
    if not isinstance(ids, list) or not all(isinstance(i, str) and i for i in ids):
        raise FormatError(path, f"'{name}' must be a list of take ids (strings)")
    dup = sorted({i for i in ids if ids.count(i) > 1})
    if dup:
        raise FormatError(path, f"'{name}' lists takes twice: {', '.join(dup)}")
    return tuple(ids)


def read_corpus(path: str | Path, *, curves: str = ".truth.csv", textgrid: str = ".TextGrid",
                require: tuple[str, ...] = ("curves", "alignment")) -> Corpus:
    """Open a corpus folder, validating its manifest and that every take has the ``require``-d files.

    Parameters
    ----------
    path : corpus folder (or its ``manifest.json``)
    curves : suffix of the curve files to use (``.truth.csv``, ``.retarget.csv`` ...)
    textgrid : suffix of the phone files to use (``.TextGrid``; ``.aligned.TextGrid`` for what
        an aligner found, ``dam corpus --channel``)
    require : parts each train and test take must have: ``"capture"``, ``"curves"``, ``"alignment"``
    """
    path = Path(path)
    if path.name == "manifest.json":
        path = path.parent
    mpath = path / "manifest.json"
    unknown = sorted(set(require) - set(PARTS))
    if unknown:
        raise DamError(f"require names unknown parts {unknown}; parts are {', '.join(PARTS)}")
    if not path.exists():
        raise FileAccessError(path, "no such file or folder")
    if not path.is_dir() or not mpath.is_file():
        raise FormatError(path, "not a corpus folder: no manifest.json")
    manifest = read_json_object(mpath, format=CORPUS_FORMAT, version=CORPUS_VERSION)
    train, test = _ids(mpath, manifest, "train"), _ids(mpath, manifest, "test")
    both = sorted(set(train) & set(test))
    if both:
        raise FormatError(mpath, f"takes in both train and test: {', '.join(both)}")
    fps = manifest.get("fps")
    if fps is not None and not (isinstance(fps, (int, float)) and fps > 0):
        raise FormatError(mpath, f"fps must be a positive number, got {fps!r}")
    controls = manifest.get("controls")
    if controls is not None and not (isinstance(controls, list) and all(isinstance(c, str) for c in controls)):
        raise FormatError(mpath, "controls must be a list of control names")
    controls = None if controls is None else tuple(controls)
    fps = None if fps is None else float(fps)
    folder = path / "takes"
    lost = _lost_frames(mpath, manifest, curves)
    takes = {i: CorpusTake(i, split, folder, curves, fps, controls, textgrid, lost.get(i, ()))
             for split, ids in (("train", train), ("test", test)) for i in ids}
    needed = {"curves": lambda t: [t.path(curves)], "alignment": lambda t: [t.path(textgrid)],
              "capture": lambda t: [] if t.capture_path else [t.path(".c3d")]}
    missing = [str(p.relative_to(path)) for t in takes.values() for part in require for p in needed[part](t)
               if not p.is_file()]
    if missing:
        more = f" (and {len(missing) - 5} more)" if len(missing) > 5 else ""
        raise FormatError(mpath, f"takes listed without their files: {', '.join(missing[:5])}{more}")
    return Corpus(path, manifest, train, test, takes, fps, controls)
