"""Paper 1's local scheme: the Safe Motion Unit's velocity scaling (:mod:`.smu`), null-space
reflected-mass minimisation (:mod:`.massmin`), the Cartesian reference and impedance law
(:mod:`.reference`, :mod:`.impedance`), assembled as torque controllers (:mod:`.scheme`).

Entry point: :func:`run` (the nominal, SMU, SMU + mass minimisation controllers).
"""

from qpctrl.local.scheme import (
    CONTROLLERS,
    LocalController,
    LocalOptions,
    path_deviation,
    run_local,
)

run = run_local

__all__ = [
    "CONTROLLERS",
    "LocalController",
    "LocalOptions",
    "path_deviation",
    "run",
    "run_local",
]
