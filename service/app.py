"""The FastAPI application: settings, database, migrations and robot link wired in the lifespan.

Nothing is opened at import time (uvicorn may spawn workers, and zenoh must never be forked):
the engine, migrations and the zenoh session belong to the lifespan of one app instance.
"""

from __future__ import annotations

import json
from collections.abc import AsyncIterator
from contextlib import asynccontextmanager
from typing import Any

import anyio
from fastapi import FastAPI, Request
from fastapi.encoders import jsonable_encoder
from fastapi.exceptions import RequestValidationError
from fastapi.responses import JSONResponse

from policy_runtime.protocol.local_only import check_local
from service.after_answer import AfterAnswer
from service.api import accounts, analysis, audit_log, robots, studies, tablet, trials
from service.db.engine import make_engine, upgrade
from service.errors import DomainError
from service.limits import (
    BodyLimit,
    DatabaseGate,
    Notifier,
    RequestDeadline,
    StreamSlots,
    TrialVersions,
)
from service.robot_events import DatabaseSink
from service.robot_link import RobotLink
from service.security_headers import SecurityHeaders
from service.settings import Settings
from service.web import audit_page, install_web

UPLOAD_ROUTES = (("POST", r"/api/studies"), ("POST", r"/studies"))  # protocol uploads


class AsciiJSONResponse(JSONResponse):
    """JSON with every non-ASCII character escaped, so that any str can be written."""

    def render(self, content: Any) -> bytes:
        return json.dumps(content, separators=(",", ":")).encode("ascii")


def create_app(settings: Settings | None = None) -> FastAPI:
    settings = settings or Settings()
    if settings.robot_link_enabled and settings.zenoh_config is None:
        check_local(settings.zenoh_connect)  # no config, no login: this machine only

    @asynccontextmanager
    async def lifespan(app: FastAPI) -> AsyncIterator[None]:
        settings.ensure_dirs()
        engine = make_engine(settings.resolved_database_url, pool_size=settings.pool_size)
        if settings.apply_migrations:
            upgrade(engine)
        settings.ensure_dirs()  # the files migrations made, 0600 as well
        anyio.to_thread.current_default_thread_limiter().total_tokens = settings.thread_count
        app.state.engine = engine
        app.state.settings = settings
        app.state.db_gate = DatabaseGate(settings)
        app.state.after_answer = AfterAnswer()
        app.state.notifier = Notifier()
        app.state.trial_versions = TrialVersions(engine, app.state.notifier)
        app.state.streams = StreamSlots(
            settings.event_streams_per_user, settings.event_streams_total
        )
        app.state.robot = None
        if settings.robot_link_enabled:
            app.state.robot = RobotLink(settings, DatabaseSink(engine))
            app.state.robot.add_listener(app.state.notifier.bump)
            app.state.robot.open()
        try:
            yield
        finally:
            await app.state.after_answer.drain(settings.db_wait_s)
            if app.state.robot is not None:
                app.state.robot.close()
            app.state.trial_versions.close()
            engine.dispose()

    docs = settings.api_docs  # off by default: Swagger's page loads its code from a CDN
    app = FastAPI(
        title="navstudy",
        version="0.1.0",
        summary="Human studies of social robot navigation: schedule, run, record, analyse.",
        lifespan=lifespan,
        docs_url="/docs" if docs else None,
        redoc_url=None,
        openapi_url="/openapi.json" if docs else None,
    )

    @app.exception_handler(DomainError)
    async def domain_error(_: Request, exc: DomainError) -> JSONResponse:
        return JSONResponse(exc.body(), status_code=exc.status_code)

    @app.exception_handler(RequestValidationError)
    async def invalid_request(_: Request, exc: RequestValidationError) -> JSONResponse:
        """FastAPI's own 422, written as ASCII-escaped JSON: it echoes the input, and a lone
        surrogate (JSON may carry ``"\\ud800"``) has no UTF-8 form, so the default's answer
        failed with a 500."""
        return AsciiJSONResponse({"detail": jsonable_encoder(exc.errors())}, status_code=422)

    @app.get("/api/health", tags=["health"])
    async def health() -> dict[str, str]:
        """Liveness for load balancers and the demo; the only anonymous endpoint. Answered on
        the event loop: no thread, no database, so it answers while both are busy."""
        return {"status": "ok"}

    app.include_router(accounts.router)
    app.include_router(studies.router)
    app.include_router(trials.router)
    app.include_router(robots.router)
    app.include_router(tablet.router)
    app.include_router(analysis.router)
    app.include_router(audit_log.router)
    app.include_router(audit_page.router)
    install_web(app)
    app.add_middleware(RequestDeadline, timeout_s=settings.request_timeout_s)
    app.add_middleware(
        BodyLimit,
        default=settings.max_body_bytes,
        large=settings.max_upload_bytes,
        large_routes=UPLOAD_ROUTES,
        timeout_s=settings.body_timeout_s,
    )
    app.add_middleware(SecurityHeaders)  # outermost: the limits' own answers carry them too
    return app
