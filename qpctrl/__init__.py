"""Online control, one sub-package per scheme; imports the kernel (:mod:`safemotion`) only.

* :mod:`qpctrl.wbc`: the QP whole-body controller that tracks a Plan at 1 kHz (tasks and
  constraints as objects, numpy reference build and compiled C build);
* :mod:`qpctrl.local`: paper 1's local scheme (Safe Motion Unit, null-space reflected-mass
  minimisation, Cartesian impedance);
* :mod:`qpctrl.rcm`: paper 2's RCM controllers (position, impedance, hybrid) through a trocar;
* :mod:`qpctrl.sim`: the MuJoCo simulation they all run in (friction and armature mismatch,
  payload, force pulse, body wall and tissue).

Each scheme has one entry point ``run(scenario, ...)``. ``qpctrl`` never imports ``planner``.
"""
