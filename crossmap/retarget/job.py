"""Retargeting files: one capture file to a curves file (and a report), as ``crossmap retarget`` does.

A :class:`RetargetJob` holds what every take of a run shares (the rig, the key faces or a mapper
file, parameter overrides, reader and writer options); it is a small frozen record of paths and
numbers, so batch workers (:mod:`crossmap.batch`) receive it cheaply and build the rig and the
fitted mapper once per process. :func:`retarget_file` runs one take; :func:`batch_task` is the
task :func:`crossmap.batch.run_batch` runs per item.

Routes: ``keys`` → key-face (the mapper is fitted once on the keys file's capture); ``mapper``
→ a mapper file from ``crossmap train`` (or any saved :class:`~crossmap.mapper.estimator.CrossMapper`,
refused when fitted for another rig); neither → geometric, fitted on each capture itself, by
labels (or ``v<index>`` tracks) unless closest points are asked for. A label map renames every
capture's markers first (the keys file's capture too).

A take writes its report (when asked for) before its curves, so curves on disk mean the take is
done: an interrupted batch resumes at the first take without them.
"""

from __future__ import annotations

import functools
import math
from dataclasses import dataclass, field
from pathlib import Path

from crossmap.core.capture import Capture
from crossmap.core.curves import Curves
from crossmap.errors import CaptureError, CrossmapError, FormatError
from crossmap.io import curves_options, load_as, load_rig, save
from crossmap.io.keys import read_keys
from crossmap.mapper import CrossMapper, Retarget, load_mapper
from crossmap.markers.correspond import METHODS
from crossmap.markers.labelmap import read_label_map, read_landmarks, relabel
from crossmap.retarget.report import frame_ranges, summary, write_report
from crossmap.solve.prior import fit_prior

__all__ = ["RetargetJob", "ResidualLimitError", "OVERRIDES", "WRITER_FLAGS", "retarget_file", "batch_task",
           "load_capture"]

#: Mapper parameters the command line can set (or override in a mapper file).
OVERRIDES = ("l1", "l2", "smooth", "neutral_frame")
#: Writer options the command line can set (checked against the output's writer).
WRITER_FLAGS = ("reduce", "time_unit", "node")


class ResidualLimitError(Exception):
    """A take was retargeted and written, but some frame's RMS residual exceeds the limit."""


@dataclass(frozen=True)
class RetargetJob:
    """The shared part of a retarget run.

    Attributes
    ----------
    rig : str
        Rig path (OBJ folder, ``.glb``/``.gltf``, ``.npz``, ICT-FaceKit folder).
    keys : str, optional
        Key-face file (``keys.json``); its ``capture`` is read relative to it.
    mapper : str, optional
        Mapper file (``.npz``).
    overrides : tuple of (name, value)
        Mapper parameters among :data:`OVERRIDES`.
    units, up : str
        Capture reader options: units overriding the file's, and the vertical axis (``y``/``z``).
    rig_units : str, optional
        Rig reader option.
    reduce : float, optional
        Keyframe reduction tolerance for the writers that support it.
    max_residual : float, optional
        Limit in mm on every frame's RMS marker residual.
    progress : bool
        Progress bars while solving.
    prior : tuple of str
        Curve files whose controls' prior (:func:`crossmap.solve.prior.fit_prior`) the geometric
        route uses instead of the default; empty: the mapper's ``prior="auto"``.
    no_prior : bool
        The geometric route solves without a prior, landmark captures too.
    face_width : float, optional
        MediaPipe reader option: the face's width in cm (:mod:`crossmap.io.mediapipe`).
    labels : str, optional
        Label map file (JSON, capture label -> marker site, :mod:`crossmap.markers.labelmap`).
    correspondence : {"auto", "labels", "vertices", "closest"}
        Geometric route: how markers find the rig; ``closest`` only when asked for.
    anchors : str, optional
        Geometric route, ``closest``: JSON file of capture label -> rig vertex index.
    region : str, optional
        Geometric route, ``closest``: the rig region the capture covers.
    format : str, optional
        Output format name, overriding the suffix (``livelink``, ``curves-csv`` ...).
    time_unit, node : str, optional
        ``.anim`` writer options (Maya time unit, blendShape node).
    """

    rig: str
    keys: str | None = None
    mapper: str | None = None
    overrides: tuple = field(default=())
    units: str | None = None
    up: str = "y"
    rig_units: str | None = None
    reduce: float | None = None
    max_residual: float | None = None
    progress: bool = False
    prior: tuple = field(default=())
    no_prior: bool = False
    face_width: float | None = None
    labels: str | None = None
    correspondence: str = "auto"
    anchors: str | None = None
    region: str | None = None
    format: str | None = None
    time_unit: str | None = None
    node: str | None = None

    def __post_init__(self):
        if self.prior and self.no_prior:
            raise CrossmapError("give prior curves or no_prior, not both")
        if self.keys is not None and self.mapper is not None:
            raise CrossmapError("give the key faces (keys) or a mapper file (mapper), not both")
        if self.correspondence not in METHODS:
            raise CrossmapError(f"correspondence must be one of {', '.join(METHODS)}, got {self.correspondence!r}")
        if self.route != "geometric" and self.correspondence != "auto":
            raise CrossmapError(f"--correspondence applies to the geometric route; the {self.route} route "
                                "matches markers by the labels it was made with")
        if (self.anchors is not None or self.region is not None) and self.correspondence != "closest":
            raise CrossmapError("--anchors and --region anchor closest-point matching: give --correspondence closest")
        unknown = [k for k, _ in self.overrides if k not in OVERRIDES]
        if unknown:
            raise CrossmapError(f"cannot override {', '.join(unknown)}; overridable: {', '.join(OVERRIDES)}")
        if self.max_residual is not None and not (math.isfinite(self.max_residual) and self.max_residual > 0):
            raise CrossmapError(f"max_residual must be a positive number of mm, got {self.max_residual!r}")
        if self.reduce is not None and not (math.isfinite(self.reduce) and self.reduce >= 0):
            raise CrossmapError(f"reduce must be a tolerance >= 0, got {self.reduce!r}")
        if self.up not in ("y", "z"):
            raise CrossmapError(f"up must be 'y' or 'z', got {self.up!r}")

    @property
    def route(self) -> str:
        return "key-face" if self.keys else "mapper" if self.mapper else "geometric"

    def save_options(self, out: str | Path) -> dict:
        """The writer options for ``out`` (its format, the rig where the format embeds it,
        ``reduce``, ``time_unit``, ``node``); raises before any retargeting when ``out`` cannot
        hold curves or its writer does not take an option given."""
        return curves_options(out, format=self.format, rig=_rig(self.rig, self.rig_units),
                              **{k: getattr(self, k) for k in WRITER_FLAGS})

    def inputs(self) -> list[tuple[str, str]]:
        """``(what, path)`` of every file the job reads besides the captures (none may be written)."""
        keys_capture = []
        if self.keys and Path(self.keys).is_file():
            name = read_keys(self.keys).capture
            keys_capture = [("the key faces' capture", str(Path(self.keys).parent / name))] if name else []
        given = [("--rig", self.rig), ("--keys", self.keys), ("--mapper", self.mapper), ("--labels", self.labels),
                 ("--anchors", self.anchors)]
        return [(what, p) for what, p in given if p is not None] + keys_capture


def load_capture(path, units: str | None = None, up: str = "y", labels: str | None = None,
                 face_width: float | None = None) -> Capture:
    """A capture file, its units overridden when ``units`` is given (a MediaPipe track's face width
    when ``face_width`` is), turned y-up, its markers renamed by the label map file ``labels``
    (:func:`crossmap.markers.labelmap.relabel`)."""
    options = ({"units": units} if units else {}) | ({"face_width": face_width} if face_width else {})
    capture = load_as(path, Capture, what="capture", **options)
    if labels is not None:
        with_map = _label_map(str(labels))
        try:
            capture = relabel(capture, dict(with_map))
        except CaptureError as e:
            raise FormatError(path, f"{e} ({labels})") from None
    return capture if up == "y" else capture.to_y_up(up)


@functools.lru_cache(maxsize=4)
def _label_map(path: str) -> tuple:
    return tuple(read_label_map(path).items())


@functools.lru_cache(maxsize=4)
def _rig(path: str, units: str | None):
    return load_rig(path, **({"units": units} if units else {}))


@functools.lru_cache(maxsize=4)
def _prior(paths: tuple):
    """The prior fitted to the curve files ``paths`` (once per process)."""
    return fit_prior([load_as(p, Curves) for p in paths], source=", ".join(map(str, paths)))


@functools.lru_cache(maxsize=4)
def _shared_mapper(job: RetargetJob) -> CrossMapper | None:
    """The mapper every take of ``job`` shares (None for the geometric route, fitted per take)."""
    rig = _rig(job.rig, job.rig_units)
    overrides = dict(job.overrides)
    if job.mapper:
        return load_mapper(job.mapper, rig).set_params(**overrides, progress=job.progress)
    if job.keys:
        keys = read_keys(job.keys)
        if keys.capture is None:
            raise FormatError(job.keys, "names no capture of the key faces ('capture': 'keys.c3d')")
        path = Path(job.keys).parent / keys.capture
        keys_capture = load_capture(path, job.units, job.up, job.labels)
        try:
            return CrossMapper(rig=rig, route="key-face", progress=job.progress, **overrides).fit(keys_capture, keys)
        except CaptureError as e:
            raise FormatError(path, str(e)) from None
    return None


def _geometric(job: RetargetJob, rig) -> CrossMapper:
    """The geometric route's (unfitted) mapper: each capture is its own fit."""
    landmarks = None if job.anchors is None else read_landmarks(job.anchors)
    prior = "off" if job.no_prior else _prior(job.prior) if job.prior else "auto"
    return CrossMapper(rig=rig, progress=job.progress, correspondence=job.correspondence, landmarks=landmarks,
                       region=job.region, prior=prior, **dict(job.overrides))


def retarget_capture(job: RetargetJob, capture: Capture) -> tuple[CrossMapper, Retarget]:
    """Retarget an in-memory capture with ``job``'s rig and route."""
    rig = _rig(job.rig, job.rig_units)
    mapper = _shared_mapper(job)
    if mapper is None:
        mapper = _geometric(job, rig).fit(capture)
    return mapper, mapper.retarget(capture)


def retarget_file(job: RetargetJob, capture_path, out, *, report=None) -> tuple[dict, str | None]:
    """Retarget one capture file into ``out`` (any curves format), optionally with a report.

    Nothing is written unless the retarget succeeds; then the report folder, then ``out`` (each
    atomically: the curves last, so they mark the take done). A capture error (units, labels)
    names the capture file. Returns the :func:`crossmap.retarget.report.summary` and, when
    ``job.max_residual`` is exceeded, the message listing the frames over it (the files are
    written all the same).
    """
    options = job.save_options(out)
    capture = load_capture(capture_path, job.units, job.up, job.labels, job.face_width)
    _shared_mapper(job)  # the key faces' own errors name their files
    try:
        mapper, result = retarget_capture(job, capture)
    except CaptureError as e:
        raise FormatError(capture_path, str(e)) from None
    rig = _rig(job.rig, job.rig_units)
    name = Path(capture_path).name
    info = summary(result, route=mapper.route, capture=name, max_residual=job.max_residual)
    if report is not None:
        write_report(result, rig, report, route=mapper.route, capture=name, max_residual=job.max_residual)
    save(result.curves, out, **options)
    over = info["over_limit_frames"]
    message = None
    if over:
        res = info["residual_mm"]
        message = (f"{capture_path}: {len(over)} frame{'s' * (len(over) > 1)} over the limit of {job.max_residual:g} mm "
                   f"RMS marker residual (worst: frame {res['worst_frame']} at {res['frame_rms_max']:.3g} mm): "
                   f"{frame_ranges(over)}")
    return info, message


def report_folder(report_root: str | Path | None, capture) -> Path | None:
    """Where a batch writes the report of ``capture``: ``report_root/<capture stem>``."""
    return None if report_root is None else Path(report_root) / Path(capture).stem


def batch_task(item, job: RetargetJob, report_root: str | None = None) -> Path:
    """:func:`crossmap.batch.run_batch` task: ``item.input`` a capture, ``item.output`` the curves;
    the report (when ``report_root``) goes to :func:`report_folder`. A take over the residual
    limit raises :class:`ResidualLimitError` after writing, so the batch reports it."""
    report = report_folder(report_root, item.input)
    _, over = retarget_file(job, item.input, item.output, report=report)
    if over:
        raise ResidualLimitError(over)
    return item.output
