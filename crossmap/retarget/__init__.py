"""Files in, files out: what ``crossmap retarget`` runs per take.

:mod:`~crossmap.retarget.job` (a run's shared settings, one capture file to a curves file, the
batch task) and :mod:`~crossmap.retarget.report` (the residual summary ``--json`` prints, and the
report folder with tables, plots and the fitted-versus-captured picture).
"""

from crossmap.retarget.job import RetargetJob, retarget_file
from crossmap.retarget.report import summary, write_report

__all__ = ["RetargetJob", "retarget_file", "summary", "write_report"]
