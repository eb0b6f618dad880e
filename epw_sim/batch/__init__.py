"""Many runs at once: the metrics of a run (:class:`RunMetrics`), the scalar reference
(:func:`run_one`) and the batch (:func:`run_batch`) that campaigns call."""

from epw_sim.batch.run_metrics import RunMetrics, run_one
from epw_sim.batch.runner import run_batch

__all__ = ["RunMetrics", "run_batch", "run_one"]
