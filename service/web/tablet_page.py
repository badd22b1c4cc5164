"""The participant tablet's kiosk page, and the site's icon.

The page is one HTML shell; ``static/tablet.js`` does the rest. It needs no login: the tablet
authenticates with the token it got by pairing, held in its local storage and sent with every
API call.

Browsers ask for ``/favicon.ico`` on every site whatever the page links, so the icon (an SVG in
``/static``, nothing fetched from the internet) answers there as well as at its own path; without
it every first visit logged a 404.
"""

from __future__ import annotations

from fastapi import APIRouter, Request
from fastapi.responses import FileResponse, HTMLResponse

from service.web.pages import WEB_DIR, render

router = APIRouter(include_in_schema=False)
FAVICON = WEB_DIR / "static" / "favicon.svg"


@router.get("/tablet", response_class=HTMLResponse, name="tablet_page")
def tablet_page(request: Request) -> HTMLResponse:
    return render(request, "tablet.html")


@router.get("/favicon.ico", name="favicon")
def favicon() -> FileResponse:
    return FileResponse(FAVICON, media_type="image/svg+xml")
