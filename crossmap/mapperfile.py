"""The mapper file: a fitted :class:`crossmap.mapper.CrossMapper` as NPZ, never pickle.

``crossmap.save(mapper, "m.npz")`` writes kind ``mapper``: a JSON header (``mapper_version``, the
route, the parameters but the rig, the rig's control names and fingerprint, the marker labels,
the learned scalars) beside the learned arrays. The rig itself is not stored: :func:`load_mapper`
attaches the one given and refuses it unless it is the rig the mapper was fitted for (same
control names, ranges, units and shapes, :func:`crossmap.mapper.rig_fingerprint`).
"""

from __future__ import annotations

import numpy as np
from sklearn.utils.validation import check_is_fitted

from .errors import CrossmapError, FormatError
from .mapper import CrossMapper
from .prior import ControlPrior
from .rig import Rig

__all__ = ["load_mapper", "MAPPER_VERSION"]

MAPPER_VERSION = 1

_ARRAYS = ("rigid_", "reference_", "neutral_", "rotation_", "scales_", "offset_", "basis_", "solved_", "base_",
           "lo_", "hi_")
#: learned by the trained route only
_OPTIONAL = ("inv_mean_d_", "inv_mean_w_", "inv_sdd_", "inv_sdw_", "whiten_", "prior_P_", "prior_p_", "antagonist_R_")
_SCALARS = ("names_", "labels_", "rig_fingerprint_", "scale_", "space_", "face_", "method_", "alpha_", "cv_mse_",
            "forward_mse_", "inv_alpha_", "tracker_")


def _mapper_to_arrays(m: CrossMapper):
    check_is_fitted(m, "basis_")
    params = {k: v for k, v in m.get_params().items() if k != "rig"}
    if params["alphas"] is not None:
        params["alphas"] = [float(a) for a in params["alphas"]]
    if params["head_markers"] is not None:
        params["head_markers"] = [str(h) for h in params["head_markers"]]
    if isinstance(params["prior"], ControlPrior):
        params["prior"] = params["prior"].to_dict()
    meta = {"mapper_version": MAPPER_VERSION, "route": m.route, "params": params,
            **{k: _jsonable(getattr(m, k)) for k in _SCALARS if hasattr(m, k)}}
    return meta, {k: np.asarray(getattr(m, k)) for k in _ARRAYS + _OPTIONAL if hasattr(m, k)}


def _jsonable(v):
    if isinstance(v, tuple):
        return list(v)
    if isinstance(v, np.generic):
        return v.item()
    return v


def _mapper_from_arrays(meta, arrays) -> CrossMapper:
    if int(meta.get("mapper_version", 0)) > MAPPER_VERSION:
        raise CrossmapError(f"mapper_version {meta['mapper_version']} is newer than this reader ({MAPPER_VERSION})")
    params = dict(meta["params"])
    if isinstance(params.get("prior"), dict):
        params["prior"] = ControlPrior.from_dict(params["prior"])
    try:
        m = CrossMapper(**params)
    except TypeError as e:
        raise CrossmapError(f"unknown mapper parameters ({e})") from None
    for k in _SCALARS:
        if k in meta:
            setattr(m, k, tuple(meta[k]) if k in ("names_", "labels_") else meta[k])
    for k in _ARRAYS:
        setattr(m, k, np.array(arrays[k]))
    for k in _OPTIONAL:
        if k in arrays:
            setattr(m, k, np.array(arrays[k]))
    if m.route == "trained" and not hasattr(m, "whiten_"):
        raise CrossmapError("a trained mapper without its regression arrays")
    n, K = len(m.labels_), len(m.names_)
    if m.basis_.shape != (3 * n, len(m.solved_)) or m.reference_.shape != (n, 3) or m.lo_.shape != (K,):
        raise CrossmapError(f"arrays do not fit {n} markers and {K} controls")
    return m


def load_mapper(path, rig: Rig) -> CrossMapper:
    """Read a mapper file (``.npz``) and attach ``rig``; a mapper fitted for another rig is refused."""
    from .io import load_as

    m = load_as(path, CrossMapper)
    m.set_params(rig=rig)
    try:
        m._check_rig()
    except CrossmapError as e:
        raise FormatError(path, str(e)) from None
    return m


def _register() -> None:
    from .io.npz import register_kind

    register_kind("mapper", CrossMapper, _mapper_to_arrays, _mapper_from_arrays)


_register()
