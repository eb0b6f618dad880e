"""The project's one error base, :class:`EpwError`.

Every error a user can act on (a bad parameter, scenario key, message, bag or command line) is
an ``EpwError``: catch that one class at an edge to report any of them.  It derives from
``ValueError`` so that callers that catch ``ValueError`` keep working.  Each package defines its
own subclasses next to the code that raises them (``ParameterError`` in ``epw_plant.params``,
``ScenarioError`` in ``epw_core.scenario_file``, ``BagError`` in ``epw_bag.errors`` ...);
messages name the field, the value and what is allowed (see :mod:`epw_core.validate`).
"""

from __future__ import annotations


class EpwError(ValueError):
    """Base of every error the project raises for bad input (names field, value and rule)."""
