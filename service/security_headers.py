"""Response headers that keep pages with participant data out of frames, caches and guesses.

Every page's script and style comes from ``/static`` (no inline script, no CDN), so the content
security policy can allow only the service's own origin; nothing may frame a page (clickjacking
an e-stop button); the browser must not guess content types; links to elsewhere carry no path.
Participant data must not outlive the session in a shared laptop's cache or a proxy, so every
answer but the static assets is ``Cache-Control: no-store``.

A pure ASGI middleware: it only edits the start of the response, and never reads or buffers a
body (server-sent events stream through it untouched).
"""

from __future__ import annotations

from starlette.datastructures import MutableHeaders
from starlette.types import ASGIApp, Message, Receive, Scope, Send

CONTENT_SECURITY_POLICY = "; ".join(
    (
        "default-src 'self'",
        "script-src 'self'",
        "style-src 'self'",
        "img-src 'self' data:",
        "connect-src 'self'",
        "object-src 'none'",
        "base-uri 'none'",
        "form-action 'self'",
        "frame-ancestors 'none'",
    )
)
HEADERS = {
    "Content-Security-Policy": CONTENT_SECURITY_POLICY,
    "X-Frame-Options": "DENY",
    "X-Content-Type-Options": "nosniff",
    "Referrer-Policy": "no-referrer",
    "Cross-Origin-Opener-Policy": "same-origin",
}
CACHEABLE_PREFIX = "/static/"
"""The only answers a cache may keep: scripts, styles and images, the same for everyone."""


class SecurityHeaders:
    def __init__(self, app: ASGIApp) -> None:
        self.app = app

    async def __call__(self, scope: Scope, receive: Receive, send: Send) -> None:
        if scope["type"] != "http":
            await self.app(scope, receive, send)
            return
        cacheable = scope["path"].startswith(CACHEABLE_PREFIX)

        async def send_with_headers(message: Message) -> None:
            if message["type"] == "http.response.start":
                headers = MutableHeaders(scope=message)
                for name, value in HEADERS.items():
                    headers.setdefault(name, value)
                if not cacheable:
                    headers["Cache-Control"] = "no-store"
            await send(message)

        await self.app(scope, receive, send_with_headers)
