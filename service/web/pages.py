"""What every page shares: templates, the logged-in user, rendering with the session cookie.

Pages are rendered on the server with Jinja2; the few live parts (the session runner, the
tablet) are small scripts served from ``/static``. Nothing is loaded from the internet: lab
networks are often offline.
"""

from __future__ import annotations

from collections.abc import Callable
from datetime import datetime
from pathlib import Path
from typing import Any
from urllib.parse import quote

from fastapi import Depends, HTTPException, Request, status
from fastapi.responses import HTMLResponse
from fastapi.templating import Jinja2Templates
from markupsafe import Markup
from sqlmodel import Session

from service.auth import Actor, logged_in_user
from service.db.models import PlannerCondition, Study
from service.deps import get_db
from service.labels import APPROACH_LABELS, SCENARIO_LABELS
from service.timestamps import as_utc, utc_iso
from service.trial_states import STATE_LABELS
from service.web.browser_session import browser_session, save_session

WEB_DIR = Path(__file__).resolve().parent
templates = Jinja2Templates(directory=WEB_DIR / "templates")
templates.env.globals.update(
    scenario_labels=SCENARIO_LABELS,
    approach_labels=APPROACH_LABELS,
    state_labels=STATE_LABELS,
)


class LoginRequired(Exception):
    """Raised by a page dependency for an anonymous visitor; answered with a redirect."""

    def __init__(self, next_url: str) -> None:
        super().__init__(next_url)
        self.next_url = next_url


def login_url(next_url: str) -> str:
    return f"/login?next={quote(next_url, safe='/')}"


def page_user(*roles: str) -> Callable[..., Actor]:
    """A page dependency: the logged-in user holding one of ``roles`` (else login or 403)."""

    def dependency(request: Request, db: Session = Depends(get_db)) -> Actor:
        actor = logged_in_user(request, db)
        if actor is None:
            raise LoginRequired(request.url.path)
        if not actor.may(*roles):
            raise HTTPException(
                status.HTTP_403_FORBIDDEN,
                f"your account ({actor.role}) may not open this page; "
                f"it needs one of: {', '.join(roles)}",
            )
        return actor

    return dependency


def condition_label(planner: PlannerCondition, blinded: bool) -> str:
    """What the console calls a planner: its blinded code, or name and code when unblinded."""
    return f"Condition {planner.code}" if blinded else f"{planner.name} (Condition {planner.code})"


def shown_title(study: Study, actor: Actor | None) -> str:
    """The study's title as this user sees it. A title often names the planners compared (the
    paper's does), so in a blinded study an experimenter, who runs the trials, sees a neutral
    one built from the slug; admins and analysts see the title. The stored title is unchanged."""
    if study.blinded and actor is not None and actor.role == "experimenter":
        return f"Blinded study {study.slug}"
    return study.title


templates.env.globals.update(shown_title=shown_title)


def time_tag(value: datetime, style: str = "datetime") -> Markup:
    """A stored time as ``<time>`` in UTC with its zone; ``common.js`` rewrites it in the
    browser's own time zone (with that zone's name), the one the experimenter reads clocks in.
    ``style`` is ``datetime`` or ``date``."""
    moment = as_utc(value)
    shown = moment.strftime("%Y-%m-%d" if style == "date" else "%Y-%m-%d %H:%M UTC")
    return Markup('<time datetime="{}" data-style="{}">{}</time>').format(
        utc_iso(moment), style, shown
    )


templates.env.filters["time_tag"] = time_tag


def render(
    request: Request,
    template: str,
    *,
    actor: Actor | None = None,
    status_code: int = 200,
    **context: Any,
) -> HTMLResponse:
    """Render ``template`` with the CSRF token and user, and keep the session cookie."""
    settings = request.app.state.settings
    values = {
        "actor": actor,
        "csrf": browser_session(request).csrf,
        "robot_id": settings.robot_id,
        **context,
    }
    response = templates.TemplateResponse(request, template, values, status_code=status_code)
    save_session(request, response)
    return response
