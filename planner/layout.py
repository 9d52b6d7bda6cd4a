"""Where every decision variable of the OCP lies in its vector x.

:class:`VariableLayout` is the one description of x that the IPOPT NLP
(:class:`planner.ocp.TaskOcp`, which stacks the parts in this order) and the stage-ordered
NLP (:mod:`planner.stage_nlp`, which reorders them by stage) share.
"""

from __future__ import annotations

import dataclasses

import numpy as np

__all__ = ["VariableLayout"]


@dataclasses.dataclass(frozen=True)
class VariableLayout:
    """x = (Q, V, A, T, Yn..., Ym..., H), each part column-major: Q, V (n, K) node positions
    and velocities, A (n, S N) normalised accelerations, T (S,) durations, per POI Yn (n, K)
    and Ym (n, C S N) the lifted y at the nodes and check points, H (1, S N) the interval
    lengths (free mesh only).

    Attributes:
        n: joints; N: intervals per segment; S: segments; K: nodes (S N + 1).
        P: POIs with lifted y (0 without safety); C: check points per interval.
        free_mesh: H is part of x.
    """

    n: int
    N: int
    S: int
    K: int
    P: int
    C: int
    free_mesh: bool

    @property
    def nx(self) -> int:
        n, SN, K, P = self.n, self.S * self.N, self.K, self.P
        return 2 * n * K + n * SN + self.S + P * n * K + P * n * SN * self.C + SN * self.free_mesh

    def index(self, block: str, k: int, p: int = 0, c: int = 0) -> np.ndarray | None:
        """Indices into x of one block at node or interval ``k``: ``q``, ``v`` (n,) of node
        k; ``a_in`` / ``a_out`` (n,) the acceleration of the interval before / after node k
        (None at the first / last node); ``tau`` (1,) the duration of the segment of
        interval k; ``yn`` (n,) POI p's lifted y at node k; ``ym`` (n,) at check c of
        interval k; ``h`` (1,) the length of interval k (free mesh only)."""
        n, N, S, K, P = self.n, self.N, self.S, self.K, self.P
        j = np.arange(n)
        off_v, off_a = n * K, 2 * n * K
        off_t = off_a + n * S * N
        off_yn = off_t + S
        off_ym = off_yn + P * n * K
        off_h = off_ym + P * n * S * N * self.C
        if block == "q":
            return k * n + j
        if block == "v":
            return off_v + k * n + j
        if block == "a_in":
            return off_a + (k - 1) * n + j if k > 0 else None
        if block == "a_out":
            return off_a + k * n + j if k < K - 1 else None
        if block == "tau":
            return np.array([off_t + min(k // N, S - 1)])
        if block == "yn":
            return off_yn + (p * K + k) * n + j
        if block == "ym":
            m = c * S * N + k  # check point m of TaskOcp's order: check c of interval k
            return off_ym + (p * S * N * self.C + m) * n + j
        if block == "h" and self.free_mesh:
            return np.array([off_h + k])
        raise KeyError(block)
