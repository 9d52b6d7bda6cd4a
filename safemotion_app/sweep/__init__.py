"""Studies: a base scenario swept over a grid (or random samples) of its fields, every point
and method run as one task on Dask distributed, one record per task, a tidy table, figures
and a report (``safemotion sweep``).

* :mod:`~safemotion_app.sweep.study`: the study file (schema, validation, expansion);
* :mod:`~safemotion_app.sweep.tasks`: the work of one (point, method), run on a worker;
* :mod:`~safemotion_app.sweep.records`: record keys, atomic records, the table;
* :mod:`~safemotion_app.sweep.engine`: the Dask client, submission, resume, progress;
* :mod:`~safemotion_app.report.study_figures`, :mod:`~safemotion_app.report.study`: the outputs.
"""

from safemotion_app.sweep.engine import SweepSummary, run_study
from safemotion_app.sweep.study import Study, load_study

__all__ = ["Study", "SweepSummary", "load_study", "run_study"]
