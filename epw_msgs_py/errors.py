"""The project's one error base, :class:`EpwError`, and the interface's own errors.

Every error a user can act on (a bad parameter, scenario key, message, bag or command line) is
an ``EpwError``: catch that one class at an edge to report any of them.  It derives from
``ValueError`` so that callers that catch ``ValueError`` keep working.  Each package defines its
own subclasses next to the code that raises them (``ParameterError`` in ``epw_plant.params``,
``ScenarioError`` in ``epw_msgs_py.scenario_file`` ...); messages name the field, the value and
what is allowed (see :mod:`epw_msgs_py.validate`).
"""

from __future__ import annotations


class EpwError(ValueError):
    """Base of every error the project raises for bad input (names field, value and rule)."""


class ContractError(EpwError):
    """A value does not satisfy the topic contract (names the field, the value and the rule)."""

    def __init__(self, field: str, value: object, rule: str) -> None:
        self.field = field
        self.value = value
        self.rule = rule
        super().__init__(f"{field}={value!r}: {rule}")


class DefinitionError(EpwError):
    """A message type name is malformed or its definition files cannot be found."""


class BagError(EpwError):
    """A bag cannot be written or read (missing, empty, truncated, corrupt or misused)."""
