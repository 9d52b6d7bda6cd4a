"""The QP whole-body controller: tracks a Plan in MuJoCo, one QP every control step, with
reflected-mass minimisation, the trocar equality and the safe speed as tasks and constraints
(one class each in :mod:`qpctrl.wbc.tasks` and :mod:`qpctrl.wbc.constraints`, registered in
their ``TASKS`` and ``CONSTRAINTS``).

Entry point: :func:`run` (or :func:`run_tracking` for the controller's own statistics).
"""

from qpctrl.wbc.controller import QPTrackingController, WBCGains
from qpctrl.wbc.run import run, run_tracking, tracking_error

__all__ = ["QPTrackingController", "WBCGains", "run", "run_tracking", "tracking_error"]
