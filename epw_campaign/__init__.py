"""Monte Carlo / grid campaigns over scenario quantities (``epw-campaign``).

``spec`` parses and validates a campaign file, ``sampling`` draws its runs (seeded numpy
``Generator``), ``runner`` runs them through the batched core on a backend (local processes
or Dask distributed), ``table`` makes the one-row-per-run Parquet table with verdicts,
``report`` the Markdown + PNG report; ``execute`` ties them together.
"""

from epw_campaign.execute import execute, scenario_yaml
from epw_campaign.spec import Spec, SpecError, load_spec, parse_spec

__all__ = ["Spec", "SpecError", "execute", "load_spec", "parse_spec", "scenario_yaml"]
