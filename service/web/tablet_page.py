"""The participant tablet's kiosk page: one HTML shell; ``static/tablet.js`` does the rest.

The page itself needs no login: the tablet authenticates with the token it got by pairing,
held in its local storage and sent with every API call.
"""

from __future__ import annotations

from fastapi import APIRouter, Request
from fastapi.responses import HTMLResponse

from service.web.pages import render

router = APIRouter(include_in_schema=False)


@router.get("/tablet", response_class=HTMLResponse, name="tablet_page")
def tablet_page(request: Request) -> HTMLResponse:
    return render(request, "tablet.html")
