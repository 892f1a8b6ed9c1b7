"""Model files of every lip-sync estimator: crossmap NPZ kinds with one header convention.

A model file is a crossmap NPZ file (``allow_pickle=False``): a JSON ``meta`` entry and numeric
arrays. ``meta`` holds ``kind`` (``dam``, ``cohen_massaro``, ``mmm`` ...), crossmap's container
``format_version`` and, from here, ``model_format_version`` and the estimator's parameters;
each estimator adds its own fields (control names, phone set, training frame rate ...), and
every one carries ``training_range`` (``training_range_``: each control's lowest and highest
training value, which synthesis stays inside; files that predate it read as None). Each
estimator's module registers its kind with :func:`register_model` (below them all: no estimator
imports another), and ``pyproject.toml`` names those modules (entry points
``crossmap.npz_kinds``), so ``crossmap.load("m.npz")`` returns the fitted estimator whatever was
imported before.
"""

from __future__ import annotations

import os
from collections.abc import Callable, Mapping

import numpy as np
from sklearn.utils.validation import check_is_fitted

from crossmap.io import load_as, save
from crossmap.io.npz import register_kind

from dam.errors import DamError

__all__ = ["MODEL_FORMAT_VERSION", "MODEL_KINDS", "register_model", "header", "save_model", "load_model"]

#: 2 added every kind's ``training_range`` (synthesis stays inside the training values) and the
#: DAM's cross-validated choices (``training["selection"]``, ``training["refit_cv"]``); version 1
#: files are still read (they synthesize without the range clip).
MODEL_FORMAT_VERSION = 2

#: kind -> estimator class, of every registered lip-sync model
MODEL_KINDS: dict[str, type] = {}


def header(meta: Mapping, key: str):
    """``meta[key]``, or a clear error naming the missing header field."""
    if key not in meta:
        raise DamError(f"model header lacks {key!r}")
    return meta[key]


def _known_params(cls, params: Mapping) -> dict:
    """The saved parameters the class still takes (a newer file may carry more); JSON lists back to tuples."""
    keys = cls().get_params().keys()
    return {k: tuple(v) if isinstance(v, list) else v for k, v in dict(params).items() if k in keys}


def _training_range(arrays, n_controls: int):
    if "training_range" not in arrays:
        return None
    r = np.asarray(arrays["training_range"], dtype=np.float64)
    if r.shape != (n_controls, 2) or not (r[:, 0] <= r[:, 1]).all():
        raise DamError(f"training_range must be ({n_controls}, 2) rows of lo <= hi, got shape {r.shape}")
    return r


def register_model(kind: str, cls: type, to_arrays: Callable, from_arrays: Callable) -> None:
    """Make fitted ``cls`` estimators files of ``kind``.

    Parameters
    ----------
    to_arrays : ``to_arrays(est) -> (meta, arrays)``
        The estimator's own header fields and arrays (the common header is added here).
    from_arrays : ``from_arrays(est, meta, arrays) -> est``
        Fills ``est``, made with the file's parameters, with what ``to_arrays`` wrote.
    """
    def save_arrays(est):
        check_is_fitted(est)
        meta, arrays = to_arrays(est)
        if getattr(est, "training_range_", None) is not None:
            arrays = {**arrays, "training_range": est.training_range_}
        return {"model_format_version": MODEL_FORMAT_VERSION, "params": est.get_params(), **meta}, arrays

    def load_arrays(meta, arrays):
        version = meta.get("model_format_version")
        if not isinstance(version, int):
            raise DamError(f"{kind} model file has no model_format_version")
        if version > MODEL_FORMAT_VERSION:
            raise DamError(f"{kind} model_format_version {version} is newer than this dam supports "
                           f"({MODEL_FORMAT_VERSION}); upgrade dam to read it")
        est = from_arrays(cls(**_known_params(cls, meta.get("params", {}))), meta, arrays)
        est.training_range_ = _training_range(arrays, len(est.controls_))
        return est

    register_kind(kind, cls, save_arrays, load_arrays)
    MODEL_KINDS[kind] = cls


def save_model(estimator, path: str | os.PathLike) -> None:
    """Write a fitted lip-sync estimator to ``path`` (.npz), atomically (same as ``crossmap.save``)."""
    if not isinstance(estimator, tuple(MODEL_KINDS.values())):
        raise DamError(f"cannot save a {type(estimator).__name__} as a lip-sync model")
    save(estimator, path)


def load_model(path: str | os.PathLike):
    """Read a model file written by :func:`save_model` (or ``crossmap.save``)."""
    _register_every_kind()
    return load_as(path, *MODEL_KINDS.values(), what="lip-sync model")  # a folder is refused as one


def _register_every_kind() -> None:
    """Import the module of every NPZ kind (the entry points of ``crossmap.io.npz.KIND_MODULES``),
    so that :data:`MODEL_KINDS` knows every estimator before any was imported."""
    from importlib import import_module
    from importlib.metadata import entry_points

    from crossmap.io.npz import KIND_MODULES

    for entry in entry_points(group=KIND_MODULES):
        import_module(entry.value)
