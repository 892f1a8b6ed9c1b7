"""Retargeting files: one capture file to a curves file (and a report), as ``crossmap retarget`` does.

A :class:`RetargetJob` holds what every take of a run shares (the rig, the key faces or a mapper
file, parameter overrides, reader and writer options); it is a small frozen record of paths and
numbers, so batch workers (:mod:`crossmap.batch`) receive it cheaply and build the rig and the
fitted mapper once per process. :func:`retarget_file` runs one take; :func:`batch_task` is the
task :func:`crossmap.batch.run_batch` runs per item.

Routes: ``keys`` → key-face (the mapper is fitted once on the keys file's capture); ``mapper``
→ a mapper file from ``crossmap train`` (or any saved :class:`~crossmap.mapper.estimator.CrossMapper`,
refused when fitted for another rig); neither → geometric, fitted on each capture itself.
"""

from __future__ import annotations

import functools
import math
from dataclasses import dataclass, field
from pathlib import Path

from crossmap.core.capture import Capture
from crossmap.core.curves import Curves
from crossmap.errors import CrossmapError, FormatError
from crossmap.io import curves_options, load_as, load_rig, save
from crossmap.io.keys import read_keys
from crossmap.mapper import CrossMapper, Retarget, load_mapper
from crossmap.retarget.report import summary, write_report
from crossmap.solve.prior import fit_prior

__all__ = ["RetargetJob", "ResidualLimitError", "OVERRIDES", "retarget_file", "batch_task", "load_capture"]

#: Mapper parameters the command line can set (or override in a mapper file).
OVERRIDES = ("l1", "l2", "smooth", "neutral_frame")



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

    def __post_init__(self):
        if self.prior and self.no_prior:
            raise CrossmapError("give prior curves or no_prior, not both")
        if self.keys is not None and self.mapper is not None:
            raise CrossmapError("give the key faces (keys) or a mapper file (mapper), not both")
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
        """The writer options for ``out`` (the rig where the format embeds it, ``reduce``); raises
        before any retargeting when ``out``'s suffix cannot hold curves or cannot reduce keys."""
        return curves_options(out, reduce=self.reduce, rig=_rig(self.rig, self.rig_units))


def load_capture(path, units: str | None = None, up: str = "y", face_width: float | None = None) -> Capture:
    """A capture file, its units overridden when ``units`` is given (a MediaPipe track's face width
    when ``face_width`` is), turned y-up."""
    options = ({"units": units} if units else {}) | ({"face_width": face_width} if face_width else {})
    capture = load_as(path, Capture, **options)
    return capture if up == "y" else capture.to_y_up(up)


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
        keys_capture = load_capture(Path(job.keys).parent / keys.capture, job.units, job.up)
        return CrossMapper(rig=rig, route="key-face", progress=job.progress, **overrides).fit(keys_capture, keys)
    return None


def retarget_capture(job: RetargetJob, capture: Capture) -> tuple[CrossMapper, Retarget]:
    """Retarget an in-memory capture with ``job``'s rig and route."""
    rig = _rig(job.rig, job.rig_units)
    mapper = _shared_mapper(job)
    if mapper is None:
        prior = "off" if job.no_prior else _prior(job.prior) if job.prior else "auto"
        mapper = CrossMapper(rig=rig, progress=job.progress, prior=prior, **dict(job.overrides)).fit(capture)
    return mapper, mapper.retarget(capture)


def retarget_file(job: RetargetJob, capture_path, out, *, report=None) -> tuple[dict, str | None]:
    """Retarget one capture file into ``out`` (any curves format), optionally with a report.

    Nothing is written unless the retarget succeeds; then ``out`` (atomically), then the report
    folder. Returns the :func:`crossmap.retarget.report.summary` and, when ``job.max_residual`` is
    exceeded, the message saying by how much (the files are written all the same).
    """
    options = job.save_options(out)
    capture = load_capture(capture_path, job.units, job.up, job.face_width)
    mapper, result = retarget_capture(job, capture)
    rig = _rig(job.rig, job.rig_units)
    save(result.curves, out, **options)
    info = summary(result, route=mapper.route, capture=Path(capture_path).name)
    if report is not None:
        write_report(result, rig, report, route=mapper.route, capture=Path(capture_path).name)
    worst = info["residual_mm"]["frame_rms_max"]
    over = None
    if job.max_residual is not None and worst is not None and worst > job.max_residual:
        over = (f"{capture_path}: frame {info['residual_mm']['worst_frame']} has an RMS marker residual of "
                f"{worst:.3g} mm, over the limit of {job.max_residual:g} mm")
    return info, over


def batch_task(item, job: RetargetJob, report_root: str | None = None) -> Path:
    """:func:`crossmap.batch.run_batch` task: ``item.input`` a capture, ``item.output`` the curves;
    the report (when ``report_root``) goes to ``report_root/<capture stem>``. A take over the
    residual limit raises :class:`ResidualLimitError` after writing, so the batch reports it."""
    report = None if report_root is None else Path(report_root) / Path(item.input).stem
    _, over = retarget_file(job, item.input, item.output, report=report)
    if over:
        raise ResidualLimitError(over)
    return item.output
