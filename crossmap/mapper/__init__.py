"""Cross-mapping: routes from a capture to a rig's controls (see :mod:`crossmap.mapper.estimator`)."""

from crossmap.mapper.estimator import ROUTES, CrossMapper, Retarget, rig_fingerprint
from crossmap.mapper.file import MAPPER_VERSION, load_mapper

__all__ = ["CrossMapper", "Retarget", "ROUTES", "rig_fingerprint", "load_mapper", "MAPPER_VERSION"]
