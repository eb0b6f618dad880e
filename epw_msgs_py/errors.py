"""Exception types of epw_msgs_py (all are ValueError subclasses)."""

from __future__ import annotations


class ContractError(ValueError):
    """A value does not satisfy the topic contract (names the field, the value and the rule)."""

    def __init__(self, field: str, value: object, rule: str) -> None:
        self.field = field
        self.value = value
        self.rule = rule
        super().__init__(f"{field}={value!r}: {rule}")


class DefinitionError(ValueError):
    """A message type name is malformed or its definition files cannot be found."""


class BagError(ValueError):
    """A bag cannot be written or read (missing, empty, truncated, corrupt or misused)."""
