"""Access control and response headers: the optional API token, CORS, hardening headers.

- **Token.** With ``API_TOKEN`` set, every ``/api/v1/`` call except the
  health check and the OpenAPI document needs ``Authorization: Bearer
  <token>``; ``?access_token=<token>`` is accepted too (RFC 6750 section 2.3),
  and so is the :data:`ACCESS_COOKIE` that ``POST /api/v1/access``
  (:mod:`.access`) sets, for what a browser cannot give headers to: an
  ``EventSource`` stream, an ``<img>`` or a download link. The first of
  header, query and cookie that is present decides. Wrong or missing: 401
  with ``WWW-Authenticate``.
- **CORS.** A request whose ``Origin`` is in ``CORS_ORIGINS`` (or any origin
  with ``"*"``) gets ``Access-Control-Allow-*`` headers; preflight ``OPTIONS``
  requests need no token.
- **Headers.** ``nosniff``, no referrer (job ids are capabilities and must not
  leak through ``Referer``), ``no-store`` on API answers, a strict content
  security policy on the web client.
"""

from __future__ import annotations

import hmac

from flask import current_app, request

from .errors import error_response

PUBLIC_ENDPOINTS = {"meta.health", "meta.openapi"}
"""API endpoints open without the token."""

ACCESS_COOKIE = "svbrdf_access"
"""The cookie that carries the token for the browser (``HttpOnly``, ``SameSite=Strict``, path ``/api/``)."""

CLIENT_CSP = ("default-src 'self'; img-src 'self' blob: data:; media-src 'self' blob: mediastream:; "
              "connect-src 'self'; style-src 'self'; script-src 'self'; object-src 'none'; base-uri 'none'; "
              "frame-ancestors 'none'")


def _presented_token():
    """The token the request presents: the ``Bearer`` header, else ``access_token``, else the cookie; or None."""
    header = request.headers.get("Authorization", "")
    if header[:7].lower() == "bearer ":
        return header[7:].strip()
    query = request.args.get("access_token")
    return query if query is not None else request.cookies.get(ACCESS_COOKIE)


def check_token():
    """``before_request``: refuse API calls without the configured token."""
    token = current_app.config["API_TOKEN"]
    if not token or not request.path.startswith("/api/") or request.method == "OPTIONS":
        return None
    if request.endpoint in PUBLIC_ENDPOINTS:
        return None
    presented = _presented_token()
    if presented is not None and hmac.compare_digest(presented.encode(), token.encode()):
        return None
    response = error_response(401, "unauthorized", "This server needs an API token: send it as "
                                                   "'Authorization: Bearer <token>'." if presented is None else
                              "The API token is wrong.")
    response.headers["WWW-Authenticate"] = 'Bearer realm="svbrdf"'
    return response


def add_headers(response):
    """``after_request``: CORS and hardening headers."""
    headers = response.headers
    headers.setdefault("X-Content-Type-Options", "nosniff")
    headers.setdefault("Referrer-Policy", "no-referrer")
    if request.path.startswith("/api/"):
        headers.setdefault("Cache-Control", "no-store")
        origin = request.headers.get("Origin")
        allowed = current_app.config["CORS_ORIGINS"]
        if origin and ("*" in allowed or origin in allowed):
            headers["Access-Control-Allow-Origin"] = "*" if "*" in allowed else origin
            headers.add("Vary", "Origin")
            headers["Access-Control-Allow-Headers"] = "Authorization, Content-Type, Last-Event-ID"
            headers["Access-Control-Allow-Methods"] = "GET, POST, DELETE, OPTIONS"
            headers["Access-Control-Expose-Headers"] = "Location"
            headers["Access-Control-Max-Age"] = "600"
    elif response.mimetype == "text/html":
        headers.setdefault("Content-Security-Policy", CLIENT_CSP)
        headers.setdefault("Permissions-Policy", "camera=(self)")
    return response


def init_app(app):
    """Register the token check and the header filter."""
    app.before_request(check_token)
    app.after_request(add_headers)
