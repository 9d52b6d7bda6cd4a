"""The safemotion application: the ``safemotion`` command line and its commands, the
comparison of controllers, reports, figures and the README generator. The only package that
imports both :mod:`planner` and :mod:`qpctrl` (which import only the kernel, :mod:`safemotion`).
"""
