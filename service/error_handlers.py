"""How the JSON API answers an error; the pages (:mod:`service.web`) answer theirs with a page
and fall back on :func:`domain_error` for every request that is not one.

A :class:`service.errors.DomainError` answers its own status and body; FastAPI's 422 for an
invalid request is written as ASCII-escaped JSON (it echoes the input, see
:func:`invalid_request`).
"""

from __future__ import annotations

import json
from typing import Any

from fastapi import FastAPI, Request
from fastapi.encoders import jsonable_encoder
from fastapi.exceptions import RequestValidationError
from fastapi.responses import JSONResponse

from service.errors import DomainError


class AsciiJSONResponse(JSONResponse):
    """JSON with every non-ASCII character escaped, so that any str can be written."""

    def render(self, content: Any) -> bytes:
        return json.dumps(content, separators=(",", ":")).encode("ascii")


async def domain_error(_: Request, exc: DomainError) -> JSONResponse:
    """The error's status and body (:meth:`service.errors.DomainError.body`)."""
    return JSONResponse(exc.body(), status_code=exc.status_code)


async def invalid_request(_: Request, exc: RequestValidationError) -> JSONResponse:
    """FastAPI's own 422, written as ASCII-escaped JSON: it echoes the input, and a lone
    surrogate (JSON may carry ``"\\ud800"``) has no UTF-8 form, so the default's answer
    failed with a 500."""
    return AsciiJSONResponse({"detail": jsonable_encoder(exc.errors())}, status_code=422)


def install_error_handlers(app: FastAPI) -> None:
    """Answer domain errors and invalid requests as above (:func:`service.web.install_web` then
    puts the pages' handlers in front)."""
    app.exception_handler(DomainError)(domain_error)
    app.exception_handler(RequestValidationError)(invalid_request)
