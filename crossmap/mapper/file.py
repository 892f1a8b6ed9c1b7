"""The mapper file: a fitted :class:`crossmap.mapper.estimator.CrossMapper` as NPZ, never pickle.

``crossmap.save(mapper, "m.npz")`` writes kind ``mapper``: a JSON header (``mapper_version``, the
route, the parameters but the rig (a custom control prior by its mean and covariance), the rig's
control names and fingerprint, the marker labels, the learned scalars) beside the learned
arrays. The rig itself is not stored: :func:`load_mapper` attaches the one given and refuses it
unless it is the rig the mapper was fitted for (same control names, ranges, units and shapes,
:func:`crossmap.mapper.estimator.rig_fingerprint`).
"""

from __future__ import annotations

import numpy as np
from sklearn.utils.validation import check_is_fitted

from crossmap.core.rig import Rig
from crossmap.errors import CrossmapError, FormatError
from crossmap.io import load_as
from crossmap.io.npz import register_kind
from crossmap.mapper.estimator import CrossMapper
from crossmap.solve.prior import ControlPrior

__all__ = ["load_mapper", "MAPPER_VERSION"]

#: 2: the rig's control names are ``controls_`` (version 1 called them ``names_``; still read).
#: 3: the control prior (parameters ``prior``, ``prior_weight``, ``antagonists``; a custom prior's
#: mean and covariance in the header; its rows ``prior_P_``, ``prior_p_``, ``antagonist_R_``) and
#: ``tracker_``; versions 1 and 2 have none and are read with the defaults, which add no prior rows.
#: 4: ``prior_relative`` (the prior only along the directions the data determine less well); version
#: 3 files had the prior along every direction and are read so (``prior_relative=None``)
#: 5: ``mouth_weight`` and ``mouth_sites_`` (the lip aperture and mouth width weighted in a solve
#: with a prior); older files had none and are read so (``mouth_weight=0``)
MAPPER_VERSION = 5

_ARRAYS = ("rigid_", "reference_", "neutral_", "rotation_", "scales_", "offset_", "basis_", "solved_", "base_",
           "lo_", "hi_")
#: learned by the trained route only
_OPTIONAL = ("inv_mean_d_", "inv_mean_w_", "inv_sdd_", "inv_sdw_", "whiten_")
#: learned by the geometric route when the solve has a prior (version 3; the mouth's sites version 5)
_PRIOR = ("prior_P_", "prior_p_", "antagonist_R_", "mouth_sites_")
_SCALARS = ("controls_", "labels_", "rig_fingerprint_", "scale_", "space_", "face_", "method_", "alpha_", "cv_mse_",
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
    if params["landmarks"] is not None:
        params["landmarks"] = {str(k): int(v) for k, v in params["landmarks"].items()}
    if params["region"] is not None and not isinstance(params["region"], str):
        params["region"] = [int(v) for v in params["region"]]
    meta = {"mapper_version": MAPPER_VERSION, "route": m.route, "params": params,
            **{k: _jsonable(getattr(m, k)) for k in _SCALARS if hasattr(m, k)}}
    return meta, {k: np.asarray(getattr(m, k)) for k in _ARRAYS + _OPTIONAL + _PRIOR if hasattr(m, k)}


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
    if int(meta.get("mapper_version", 0)) == 3:
        params.setdefault("prior_relative", None)
    if int(meta.get("mapper_version", 0)) <= 4:
        params.setdefault("mouth_weight", 0.0)
    if isinstance(params.get("prior"), dict):
        params["prior"] = ControlPrior.from_dict(params["prior"])
    try:
        m = CrossMapper(**params)
    except TypeError as e:
        raise CrossmapError(f"unknown mapper parameters ({e})") from None
    if "names_" in meta:  # version 1
        meta = {**meta, "controls_": meta["names_"]}
    for k in _SCALARS:
        if k in meta:
            setattr(m, k, tuple(meta[k]) if k in ("controls_", "labels_") else meta[k])
    for k in _ARRAYS:
        setattr(m, k, np.array(arrays[k]))
    for k in _OPTIONAL + _PRIOR:
        if k in arrays:
            setattr(m, k, np.array(arrays[k]))
    if m.route == "trained" and not hasattr(m, "whiten_"):
        raise CrossmapError("a trained mapper without its regression arrays")
    n, K = len(m.labels_), len(m.controls_)
    if m.basis_.shape != (3 * n, len(m.solved_)) or m.reference_.shape != (n, 3) or m.lo_.shape != (K,):
        raise CrossmapError(f"arrays do not fit {n} markers and {K} controls")
    return m


def load_mapper(path, rig: Rig) -> CrossMapper:
    """Read a mapper file (``.npz``) and attach ``rig``; a mapper fitted for another rig is refused."""
    m = load_as(path, CrossMapper, what="mapper")
    m.set_params(rig=rig)
    try:
        m._check_rig()
    except CrossmapError as e:
        raise FormatError(path, str(e)) from None
    return m


register_kind("mapper", CrossMapper, _mapper_to_arrays, _mapper_from_arrays)
