"""Offline planner: time-optimal control of a scenario's task with safety curves.

* :mod:`planner.ocp`: the multi-segment free-time OCP (CasADi + IPOPT), :class:`TaskOcp`;
* :mod:`planner.guesses`: IK initial guesses on the nominal and low-reflected-mass branches;
* :mod:`planner.solve`: multi-start orchestration -> :class:`~safemotion.artifacts.Plan`
  (:func:`plan_ocp`);
* :mod:`planner.toppra_baseline`: the nominal path retimed by toppra (:func:`plan_toppra`);
* :mod:`planner.lower_bound`: lower bounds on the cycle time (:func:`lower_bound`).

``planner`` never imports ``qpctrl``.
"""
