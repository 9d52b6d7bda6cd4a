"""Paper 2's RCM controllers (position, impedance, hybrid force/position) that keep a tool
shaft through its trocar while the tip follows a path (:mod:`qpctrl.rcm.control`).

Entry point: :func:`run` (or :func:`simulate` for the Log and its RCM summary apart).
"""

from qpctrl.rcm.control import CONTROLLERS, RcmPath, RcmRun, run, simulate

__all__ = ["CONTROLLERS", "RcmPath", "RcmRun", "run", "simulate"]
