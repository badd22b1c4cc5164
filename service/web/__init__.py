"""The pages: experimenter console, participant tablet, analyst page (server-rendered).

:func:`install_web` adds them to the app: routers, ``/static`` (every asset is served from here,
no CDN), and error handling that answers a page with a page (a redirect to the login, or an
error page saying what to do) while the JSON API keeps answering JSON.
"""

from __future__ import annotations

from fastapi import FastAPI, Request
from fastapi.exception_handlers import http_exception_handler
from fastapi.responses import RedirectResponse, Response
from fastapi.staticfiles import StaticFiles
from starlette.exceptions import HTTPException as StarletteHTTPException

from service import error_handlers
from service.errors import DomainError
from service.web import analyst, console, runner, tablet_page
from service.web.pages import WEB_DIR, LoginRequired, login_url, render


def _is_page(request: Request) -> bool:
    return not request.url.path.startswith(("/api/", "/web/", "/static/"))


async def login_required(request: Request, exc: LoginRequired) -> Response:
    return RedirectResponse(login_url(exc.next_url), status_code=303)


async def http_error(request: Request, exc: StarletteHTTPException) -> Response:
    if not _is_page(request):
        return await http_exception_handler(request, exc)
    return render(request, "error.html", status_code=exc.status_code, message=str(exc.detail))


async def domain_error(request: Request, exc: DomainError) -> Response:
    if not _is_page(request):
        return await error_handlers.domain_error(request, exc)
    return render(request, "error.html", status_code=exc.status_code, message=str(exc))


def install_web(app: FastAPI) -> None:
    """Add the pages, ``/static`` and the page-answering error handlers (in place of the JSON
    API's, which they fall back on) to ``app``."""
    app.mount("/static", StaticFiles(directory=WEB_DIR / "static"), name="static")
    for module in (console, runner, analyst, tablet_page):
        app.include_router(module.router)
    app.exception_handler(LoginRequired)(login_required)
    app.exception_handler(StarletteHTTPException)(http_error)
    app.exception_handler(DomainError)(domain_error)
