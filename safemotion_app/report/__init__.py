"""The output wing: it renders what the runs carry and computes nothing of its own.

* :mod:`.comparison`: ``report.md``, ``metrics.json``, ``metrics.csv`` of a comparison;
* :mod:`.console`: the terminal tables;
* :mod:`.artifacts`: the Logs, Plans, certificate and 3D view a comparison leaves behind;
* :mod:`.view`: the 3D view (one offline HTML page);
* figures (PNG, matplotlib Agg, atomic writes): :mod:`.compare_figures` (the comparison),
  :mod:`.kernel_figures` (curves, self-motion, mass grid), :mod:`.local_figures` (paper 1's
  Fig. 5 and 6), :mod:`.rcm_figures`, :mod:`.study_figures`; :mod:`.study` writes a study's
  report. :mod:`.style` holds the colours and the PNG writer they share.

Figures of runs take the checker's series the runs carry (:class:`safemotion_app.compare.Run`)
and compute them only for artifacts read from files.
"""
