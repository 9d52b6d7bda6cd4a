"""The QP whole-body controller: tracks a Plan at 1 kHz in MuJoCo, one QP every step, with
reflected-mass minimisation, the trocar equality and the safe speed as tasks and constraints.

Entry point: :func:`run` (or :func:`run_tracking` for the controller's own statistics).
"""

from qpctrl.wbc.controller import QPTrackingController, WBCGains
from qpctrl.wbc.run import run, run_tracking, tracking_error

__all__ = ["QPTrackingController", "WBCGains", "run", "run_tracking", "tracking_error"]
