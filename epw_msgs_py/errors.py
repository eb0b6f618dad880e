"""The message contract's own errors (subclasses of :class:`~epw_core.errors.EpwError`)."""

from __future__ import annotations

from epw_core.errors import EpwError


class ContractError(EpwError):
    """A value does not satisfy the topic contract (names the field, the value and the rule)."""

    def __init__(self, field: str, value: object, rule: str) -> None:
        self.field = field
        self.value = value
        self.rule = rule
        super().__init__(f"{field}={value!r}: {rule}")


class DefinitionError(EpwError):
    """A message type name is malformed or its definition files cannot be found."""
