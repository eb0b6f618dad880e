"""Analysis of a recorded run: metrics, energy, real-time timing, diagnostics, reports, figures.

One module per concern, each importing only those listed before it:

- :mod:`.topics`: the topics read, the columns of one joined sample, the plotted series;
- :mod:`.series`: bounded-memory reductions of a stream (min/max envelopes, a decimated
  polyline, time intervals);
- :mod:`.energy`: the energy balance over the sample intervals;
- :mod:`.result`: :class:`~.result.RunAnalysis`, everything found in one bag;
- :mod:`.decode`: per topic, the fast decoder of a message into columns;
- :mod:`.diagnostics`: ``/diagnostics`` per node, and the recorder's metadata record;
- :mod:`.timing`: real-time late / missed counters of the stats topics;
- :mod:`.samples`: the per-sample reductions (metrics, series, energy) of one pass;
- :mod:`.progress`: the terminal progress bar;
- :mod:`.load`: :func:`~.load.analyze_bag`, the streaming pass joining samples by stamp;
- :mod:`.plots`: the paper's Figures 5 to 15, the path and the drive state;
- :mod:`.report`: one run's summary, Markdown and JSON (:func:`~.report.write_report`);
- :mod:`.compare`: several runs side by side (:func:`~.compare.write_comparison`).

Times in the results are simulation time in s (header stamps); positions m (wheel angle x
R), velocities m/s, currents A, voltages V, torques N*m, energies J.
"""
