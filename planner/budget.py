"""The per-start budget of the OCP's multistart, and its progress lines.

One diverging start must not hold the plan: a start that IPOPT cannot bring home may run to
``max_iter`` for an hour while another start converged in seconds. Every start therefore

* ends at its time limit (``planner.start_time_limit_s``; IPOPT's ``max_wall_time`` and this
  monitor);
* ends when it diverges to non-finite iterates (cost or multipliers). Large multipliers are
  no test: in ``test_locked_null_space_reproduces_toppra`` they pass 1e19 for ~20 iterations
  of a solve that then converges, so a start whose dual infeasibility runs away (to
  ``inf_du`` of order 1e13 while its cost stays finite) is ended by the patience below, not
  by a threshold;
* ends, once some start has converged after k iterations and t seconds, at
  ``planner.start_patience`` × k iterations (at least :data:`MIN_PATIENCE_ITERATIONS`) or
  × t seconds (at least :data:`MIN_PATIENCE_S`), whichever comes first. On the shipped
  scenarios the slowest feasible start takes a little over 3 × the iterations of the first,
  hence the default 4 (``bench/bench_planner.py`` records every start's iterations);
* with ``stop_beaten`` (the planner's multistart, not the lower bound's relaxations: a
  relaxation stopped early could only end higher), ends at its first iterate whose cost is
  not below the objective of a start that has converged: it is beaten. Its cost can still
  fall below, so this trades a possibly better local optimum for the time: on the shipped
  scenarios every later start that converged ended within 0.004 % of the first converged
  one's cycle time (better or worse), in up to 1.6 times its solve time.

The caps are shared with the forked workers through shared memory written only by the parent
(:class:`SharedCaps`); a worker's :class:`IterationMonitor` (CasADi's ``iteration_callback``)
reads them at every iteration and asks IPOPT to stop (``User_Requested_Stop``), naming why.
With ``verbose`` it prints one line per start every :data:`PROGRESS_EVERY_S` seconds to stderr
(instead of IPOPT's own log): the problem (:mod:`planner.progress`), start, iteration, cost,
primal infeasibility, elapsed time.
"""

from __future__ import annotations

import math
import multiprocessing as mp
import sys
import time
from collections.abc import Sequence
from typing import Any

import casadi as ca
import numpy as np

from planner.progress import current

__all__ = ["IterationMonitor", "SharedCaps"]

#: Patience floors: a start may always run this many iterations and seconds.
MIN_PATIENCE_ITERATIONS: int = 100
MIN_PATIENCE_S: float = 60.0
#: Seconds between two progress lines of a start: half of the longest silence a long run may
#: have (10 s), since a phase's header line is followed by the NLP's build before the start's
#: first line (the xArm7's discretisation check at N = 40 had 11 s of silence at 10 s).
PROGRESS_EVERY_S: float = 5.0


class SharedCaps:
    """``[iteration cap, wall-clock deadline (time.time()), best converged objective]`` for
    every start, in shared memory inherited by forked workers (written by the parent only)."""

    def __init__(self) -> None:
        try:
            self._caps: Any = mp.get_context("fork").RawArray("d", 3)
        except ValueError:  # no fork on this platform: the starts run in this process
            self._caps = [0.0, 0.0, 0.0]
        self.reset()

    def reset(self) -> None:
        self._caps[0] = self._caps[1] = self._caps[2] = math.inf

    def set_after_converged(
        self, iterations: int, seconds: float, patience: float, t0: float, objective: float
    ) -> None:
        """A start converged after ``iterations`` and ``seconds`` (of a solve begun at
        ``t0``) to ``objective``: the others end at ``patience`` times that (with the floors),
        or when beaten (module docstring)."""
        cap = max(patience * iterations, MIN_PATIENCE_ITERATIONS)
        deadline = t0 + max(patience * seconds, MIN_PATIENCE_S)
        self._caps[0] = min(self._caps[0], cap)
        self._caps[1] = min(self._caps[1], deadline)
        self._caps[2] = min(self._caps[2], objective)

    @property
    def iterations(self) -> float:
        return float(self._caps[0])

    @property
    def deadline(self) -> float:
        return float(self._caps[1])

    @property
    def objective(self) -> float:
        return float(self._caps[2])


class IterationMonitor(ca.Callback):
    """CasADi ``iteration_callback`` of the OCP's IPOPT: budget, divergence and progress.

    Args:
        nx, ng: sizes of the NLP's x and g.
        lbg, ubg: bounds of g (for the primal infeasibility of the progress line).
        caps: the patience caps (:class:`SharedCaps`).
        time_limit_s: the start's own time limit [s].
        verbose: print progress lines.
        stop_beaten: end a start whose cost is not below a converged one's (module docstring).
    """

    def __init__(
        self,
        nx: int,
        ng: int,
        lbg: np.ndarray,
        ubg: np.ndarray,
        caps: SharedCaps,
        time_limit_s: float,
        verbose: bool,
        stop_beaten: bool = False,
    ) -> None:
        ca.Callback.__init__(self)
        self.nx, self.ng = nx, ng
        self.lbg, self.ubg = lbg, ubg
        self.caps = caps
        self.time_limit_s = time_limit_s
        self.verbose = verbose
        self.stop_beaten = stop_beaten
        self.begin("start")
        self.construct("ocp_monitor", {})

    def begin(self, name: str) -> None:
        """Before a solve: the start's name, its clock and iteration count."""
        self.start = name
        self.problem = current()
        self.t0 = self.last_print = time.perf_counter()
        self.wall0 = time.time()
        self.iteration = 0
        self.stop_reason: str | None = None

    # CasADi Callback protocol: inputs are nlpsol's outputs (x, f, g, lam_x, lam_g, lam_p)
    def get_n_in(self) -> int:
        return int(ca.nlpsol_n_out())

    def get_n_out(self) -> int:
        return 1

    def get_name_in(self, i: int) -> str:
        return str(ca.nlpsol_out(i))

    def get_name_out(self, i: int) -> str:
        return "ret"

    def get_sparsity_in(self, i: int) -> Any:
        n = ca.nlpsol_out(i)
        if n == "f":
            return ca.Sparsity.scalar()
        if n in ("x", "lam_x"):
            return ca.Sparsity.dense(self.nx)
        if n in ("g", "lam_g"):
            return ca.Sparsity.dense(self.ng)
        return ca.Sparsity(0, 0)

    def eval(self, arg: Sequence[Any]) -> list[Any]:
        self.iteration += 1
        elapsed = time.perf_counter() - self.t0
        f = float(arg[1])
        lam_g = np.asarray(arg[4]).reshape(-1)
        if not math.isfinite(f) or not np.all(np.isfinite(lam_g)):
            self.stop_reason = "diverged (non-finite iterate)"
        elif elapsed > self.time_limit_s:
            self.stop_reason = f"time limit ({self.time_limit_s:g} s)"
        elif self.iteration >= self.caps.iterations:
            self.stop_reason = (
                f"patience: {self.iteration} iterations while another start had converged"
            )
        elif time.time() > self.caps.deadline:
            self.stop_reason = f"patience: {elapsed:.0f} s while another start had converged"
        elif self.stop_beaten and f >= self.caps.objective:
            self.stop_reason = (
                f"beaten: cost {f:.4f} not below a converged start's {self.caps.objective:.4f}"
            )
        now = time.perf_counter()
        if self.verbose and (self.stop_reason or now - self.last_print >= PROGRESS_EVERY_S):
            self.last_print = now
            g = np.asarray(arg[2]).reshape(-1)
            inf_pr = float(np.max(np.maximum(self.lbg - g, g - self.ubg), initial=0.0))
            tail = f"  stopping: {self.stop_reason}" if self.stop_reason else ""
            print(
                f"  [ocp] {self.problem}: start {self.start:<10} iter {self.iteration:5d}  "
                f"cost {f:9.4f}  inf_pr {inf_pr:8.1e}  {elapsed:6.1f} s{tail}",
                file=sys.stderr,
                flush=True,
            )
        return [1 if self.stop_reason else 0]
