"""The FastAPI application: settings, database, migrations and robot link wired in the lifespan.

Nothing is opened at import time (uvicorn may spawn workers, and zenoh must never be forked):
the engine, migrations and the zenoh session belong to the lifespan of one app instance.
"""

from __future__ import annotations

from collections.abc import AsyncIterator
from contextlib import asynccontextmanager

from fastapi import FastAPI, Request
from fastapi.responses import JSONResponse

from policy_runtime.protocol.local_only import check_local
from service.api import accounts, analysis, robots, studies, tablet, trials
from service.db.engine import make_engine, upgrade
from service.errors import DomainError
from service.robot_events import DatabaseSink
from service.robot_link import RobotLink
from service.settings import Settings
from service.web import install_web


def create_app(settings: Settings | None = None) -> FastAPI:
    settings = settings or Settings()
    if settings.robot_link_enabled and settings.zenoh_config is None:
        check_local(settings.zenoh_connect)  # no config, no login: this machine only

    @asynccontextmanager
    async def lifespan(app: FastAPI) -> AsyncIterator[None]:
        settings.ensure_dirs()
        engine = make_engine(settings.resolved_database_url)
        if settings.apply_migrations:
            upgrade(engine)
        app.state.engine = engine
        app.state.settings = settings
        app.state.robot = None
        if settings.robot_link_enabled:
            app.state.robot = RobotLink(settings, DatabaseSink(engine))
            app.state.robot.open()
        try:
            yield
        finally:
            if app.state.robot is not None:
                app.state.robot.close()
            engine.dispose()

    app = FastAPI(
        title="navstudy",
        version="0.1.0",
        summary="Human studies of social robot navigation: schedule, run, record, analyse.",
        lifespan=lifespan,
    )

    @app.exception_handler(DomainError)
    async def domain_error(_: Request, exc: DomainError) -> JSONResponse:
        return JSONResponse(exc.body(), status_code=exc.status_code)

    @app.get("/api/health", tags=["health"])
    def health() -> dict[str, str]:
        """Liveness for load balancers and the demo; the only anonymous endpoint."""
        return {"status": "ok"}

    app.include_router(accounts.router)
    app.include_router(studies.router)
    app.include_router(trials.router)
    app.include_router(robots.router)
    app.include_router(tablet.router)
    app.include_router(analysis.router)
    install_web(app)
    return app
