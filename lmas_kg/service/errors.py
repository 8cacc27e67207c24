"""What the service answers when a request cannot be done (the API maps them to HTTP)."""

from typing import Any


class ServiceError(Exception):
    """A request the service cannot carry out; `rule` is a short stable id."""

    def __init__(self, rule: str, message: str, *, fields: dict[str, Any] | None = None) -> None:
        super().__init__(message)
        self.rule = rule
        self.message = message
        self.fields = fields or {}  # machine-readable members of the problem, e.g. `state`


class NotFound(ServiceError):
    pass


class Conflict(ServiceError):
    """The request does not fit the current state (no case loaded, no plan, ...)."""
