"""The audit log page of the console (admins): the filters of ``GET /api/audit`` as a GET form,
the events newest first, and an "older" link to the next page.

The filters are :class:`service.api.schemas.AuditFilter`'s, so the page and the API refuse the
same input; a refused filter is shown again with the reason (422), never a server error.
"""

from __future__ import annotations

from urllib.parse import urlencode

from fastapi import APIRouter, Depends, Request
from fastapi.responses import HTMLResponse
from pydantic import ValidationError
from sqlmodel import Session

from service import audit
from service.api.schemas import AuditFilter
from service.auth import Actor
from service.deps import get_db
from service.web.console import describe
from service.web.pages import page_user, render

router = APIRouter(include_in_schema=False)
ADMIN = page_user("admin")


@router.get("/audit", response_class=HTMLResponse)
def audit_page(
    request: Request, actor: Actor = Depends(ADMIN), db: Session = Depends(get_db)
) -> HTMLResponse:
    form = dict(request.query_params)
    try:
        filters = AuditFilter.model_validate(form)
    except ValidationError as exc:
        return render(
            request, "audit.html", actor=actor, status_code=422, form=form, error=describe(exc)
        )
    page = audit.search(db, **filters.model_dump())
    older = None
    if page.older is not None:
        older = "/audit?" + urlencode({**filters.query(), "before_id": page.older})
    return render(
        request,
        "audit.html",
        actor=actor,
        form=form,
        events=page.events,
        older_url=older,
    )
