"""Offline analysis of a recorded run: figures of merit, plots, an animation.

It reads only the recording (through :mod:`pushwatch.recording.mcap_reader`, whose errors are
:class:`pushwatch.recording.mcap_format.RecordingError`) and the bus contract's types
(:mod:`bus_schemas`); it never imports the simulator or the agents, so what it reports is an
independent check of what they claim.

- :mod:`~pushwatch.analysis.timeline`: the recording as typed per-tick numpy arrays.
- :mod:`~pushwatch.analysis.metrics`: the keys of ``pushwatch run --json`` recomputed, more
  figures, and the comparison with the simulator's RunSummary.
- :mod:`~pushwatch.analysis.geometry`: box/robot clearance to obstacle polygons (vectorised).
- :mod:`~pushwatch.analysis.figures`: PNGs (trajectories, deviation, wheel speeds, modes).
- :mod:`~pushwatch.analysis.animation`: a GIF of the run.
- :mod:`~pushwatch.analysis.command`: ``analyze_command`` for ``pushwatch analyze``.

matplotlib is imported only by figures and animation (and by the command when it draws). The
package itself imports nothing: the command line builds its parser (`resim`) without loading
numpy, which no run needs.
"""
