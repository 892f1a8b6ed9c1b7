"""Routes from a capture to a rig's controls: the :class:`CrossMapper` estimator and its file."""

from crossmap.mapper.estimator import ROUTES, CrossMapper, Retarget, rig_fingerprint
from crossmap.mapper.file import MAPPER_VERSION, load_mapper

__all__ = ["CrossMapper", "Retarget", "ROUTES", "rig_fingerprint", "load_mapper", "MAPPER_VERSION"]
