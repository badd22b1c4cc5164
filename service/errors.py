"""Errors the domain layer raises and the HTTP layer maps to status codes.

Domain code never imports FastAPI; it raises these, and ``service.app`` turns them into
422 (a field broke a rule), 404, 409 (a conflict with the current state) or 503 (robot absent).
The 422 body has FastAPI's shape (``detail: [{loc, msg, type}]``) so clients parse one format.
"""

from __future__ import annotations

from typing import Any


class DomainError(Exception):
    status_code = 400

    def body(self) -> dict[str, Any]:
        return {"detail": str(self)}


class FieldError(DomainError):
    """A request field that breaks a rule; ``loc`` is its path in the request body."""

    status_code = 422

    def __init__(self, loc: list[str | int], rule: str) -> None:
        super().__init__(f"{'.'.join(str(p) for p in loc)}: {rule}")
        self.loc = loc
        self.rule = rule

    def body(self) -> dict[str, Any]:
        return {"detail": [{"loc": ["body", *self.loc], "msg": self.rule, "type": "value_error"}]}


class NotFound(DomainError):
    status_code = 404


class Conflict(DomainError):
    """The request is well-formed but clashes with what is stored (state, uniqueness)."""

    status_code = 409

    def __init__(self, message: str, **extra: Any) -> None:
        super().__init__(message)
        self.extra = extra

    def body(self) -> dict[str, Any]:
        return {"detail": str(self), **self.extra}


class RobotUnavailable(DomainError):
    status_code = 503

    def __init__(self, robot_id: str, reason: str) -> None:
        super().__init__(f"robot {robot_id!r} is not reachable: {reason}")
        self.robot_id = robot_id

    def body(self) -> dict[str, Any]:
        return {"detail": str(self), "robot_id": self.robot_id}
