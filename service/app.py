"""The FastAPI application: settings, database, migrations and robot link wired in the lifespan.

Nothing is opened at import time (uvicorn may spawn workers, and zenoh must never be forked):
the engine, migrations and the zenoh session belong to the lifespan of one app instance.
"""

from __future__ import annotations

from collections.abc import AsyncIterator, Callable
from contextlib import AbstractAsyncContextManager, asynccontextmanager

import anyio
from fastapi import FastAPI
from sqlalchemy import Engine

from policy_runtime.protocol.local_only import check_local
from service.after_answer import AfterAnswer
from service.api import accounts, analysis, audit_log, robots, studies, tablet, trials
from service.db.engine import make_engine, upgrade
from service.error_handlers import install_error_handlers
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
ROUTERS = (accounts, studies, trials, robots, tablet, analysis, audit_log, audit_page)
"""The JSON API's routers and the audit page, in the order they are matched."""


def create_app(settings: Settings | None = None) -> FastAPI:
    """The app for ``settings`` (default: from the environment); nothing opens until its
    lifespan starts."""
    settings = settings or Settings()
    if settings.robot_link_enabled and settings.zenoh_config is None:
        check_local(settings.zenoh_connect)  # no config, no login: this machine only
    docs = settings.api_docs  # off by default: Swagger's page loads its code from a CDN
    app = FastAPI(
        title="navstudy",
        version="0.1.0",
        summary="Human studies of social robot navigation: schedule, run, record, analyze.",
        lifespan=_lifespan(settings),
        docs_url="/docs" if docs else None,
        redoc_url=None,
        openapi_url="/openapi.json" if docs else None,
    )
    install_error_handlers(app)
    app.get("/api/health", tags=["health"])(health)
    for module in ROUTERS:
        app.include_router(module.router)
    install_web(app)
    _add_limits(app, settings)
    return app


async def health() -> dict[str, str]:
    """Liveness for load balancers and the demo; the only anonymous endpoint. Answered on
    the event loop: no thread, no database, so it answers while both are busy."""
    return {"status": "ok"}


def _add_limits(app: FastAPI, settings: Settings) -> None:
    """The middleware that bounds each request (:mod:`service.limits`), with the security
    headers outermost, so that the limits' own answers carry them too."""
    app.add_middleware(RequestDeadline, timeout_s=settings.request_timeout_s)
    app.add_middleware(
        BodyLimit,
        default=settings.max_body_bytes,
        large=settings.max_upload_bytes,
        large_routes=UPLOAD_ROUTES,
        timeout_s=settings.body_timeout_s,
    )
    app.add_middleware(SecurityHeaders)


def _lifespan(settings: Settings) -> Callable[[FastAPI], AbstractAsyncContextManager[None]]:
    """What the app holds while it serves: the engine (migrated), the limits, the robot link.

    Opening and closing the database and the link block (migrations, connections, the link's
    threads joined), so they run in a worker thread, never on the event loop."""

    @asynccontextmanager
    async def lifespan(app: FastAPI) -> AsyncIterator[None]:
        engine = await anyio.to_thread.run_sync(_open_database, settings)
        anyio.to_thread.current_default_thread_limiter().total_tokens = settings.thread_count
        _hold(app, settings, engine)
        if app.state.robot is not None:
            await anyio.to_thread.run_sync(app.state.robot.open)
        try:
            yield
        finally:
            await app.state.after_answer.drain(settings.db_wait_s)
            await anyio.to_thread.run_sync(_release, app, engine)

    return lifespan


def _open_database(settings: Settings) -> Engine:
    """The engine, migrated when the settings say so; the data folder and its files private."""
    settings.ensure_dirs()
    engine = make_engine(settings.resolved_database_url, pool_size=settings.pool_size)
    if settings.apply_migrations:
        upgrade(engine)
    settings.ensure_dirs()  # the files migrations made, 0600 as well
    return engine


def _hold(app: FastAPI, settings: Settings, engine: Engine) -> None:
    """Put what the routes use on ``app.state`` (on the event loop: the notifier binds to it)."""
    app.state.engine = engine
    app.state.settings = settings
    app.state.db_gate = DatabaseGate(settings)
    app.state.after_answer = AfterAnswer()
    app.state.notifier = Notifier()
    app.state.trial_versions = TrialVersions(engine, app.state.notifier)
    app.state.streams = StreamSlots(settings.event_streams_per_user, settings.event_streams_total)
    app.state.robot = None
    if settings.robot_link_enabled:
        app.state.robot = RobotLink(settings, DatabaseSink(engine))
        app.state.robot.add_listener(app.state.notifier.bump)


def _release(app: FastAPI, engine: Engine) -> None:
    """Close the robot link, stop following commits, close the engine's connections."""
    if app.state.robot is not None:
        app.state.robot.close()
    app.state.trial_versions.close()
    engine.dispose()
