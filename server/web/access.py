"""The access URL: the server's address with its token in the fragment, as text and as a QR code.

A server that needs a token (:mod:`.security`) is opened from one URL that
carries it, ``https://192.168.1.5:8000/#token=<token>``. The fragment never
leaves the browser: it is in no request line, server log or ``Referer``.
The web client reads it, removes it from the address bar, keeps it for the
tab (``sessionStorage``), sends it as ``Authorization: Bearer`` and trades it
once for the :data:`~.security.ACCESS_COOKIE` (``POST /api/v1/access``), so
that images, event streams and downloads need no token in their URLs.

``svbrdf serve`` prints the URL and its QR code in the terminal
(:func:`terminal_qr`); ``GET /api/v1/access/qr.svg`` draws the same code for
the desktop page, and only for a client that presents the token already.

=======  ======================  ==================================================
method   path                    what
=======  ======================  ==================================================
POST     /access                 204 and the access cookie (for the token presented)
GET      /access/qr.svg          the QR code of ``PUBLIC_URL`` with the token
=======  ======================  ==================================================
"""

from __future__ import annotations

import io
import ipaddress
import secrets

import segno
from flask import Blueprint, Response, current_app, request

from .security import ACCESS_COOKIE

bp = Blueprint("access", __name__, url_prefix="/api/v1/access")

TOKEN_BYTES = 32
"""Random bytes of a generated token (``secrets.token_urlsafe``: 43 URL-safe characters)."""


def new_token():
    """A fresh random API token (:data:`TOKEN_BYTES` bytes, URL-safe base64)."""
    return secrets.token_urlsafe(TOKEN_BYTES)


def is_loopback(host):
    """Whether listening on ``host`` keeps the server to this computer (``127.0.0.0/8``, ``::1``, ``localhost``).

    Examples
    --------
    >>> is_loopback("127.0.0.1"), is_loopback("::1"), is_loopback("0.0.0.0"), is_loopback("192.168.1.5")
    (True, True, False, False)
    """
    if host == "localhost":
        return True
    try:
        return ipaddress.ip_address(host).is_loopback
    except ValueError:
        return False


def access_url(base_url, token):
    """``base_url`` with ``#token=<token>`` (unchanged without a token).

    Examples
    --------
    >>> access_url("https://192.168.1.5:8000/", "abc")
    'https://192.168.1.5:8000/#token=abc'
    """
    return f"{base_url}#token={token}" if token else base_url


def qr_code(url):
    """The QR code of ``url`` (a :class:`segno.QRCode`, error correction M)."""
    return segno.make_qr(url, error="m")


def terminal_qr(url):
    """The QR code of ``url`` as text for a terminal: two modules a line in half blocks, light on dark.

    Parameters
    ----------
    url : str

    Returns
    -------
    str
        Lines of ``█``, ``▀``, ``▄`` and spaces, quiet zone included.
    """
    out = io.StringIO()
    qr_code(url).terminal(out=out, compact=True)
    return out.getvalue()


@bp.post("")
def grant():
    """Set the access cookie to the token this request presented (the check of :mod:`.security` passed)."""
    response = Response(status=204)
    token = current_app.config["API_TOKEN"]
    if token:
        response.set_cookie(ACCESS_COOKIE, token, path="/api/", secure=request.is_secure, httponly=True,
                            samesite="Strict")
    return response


@bp.get("/qr.svg")
def qr_svg():
    """The QR code of the access URL (``PUBLIC_URL``, else this request's origin, with the token) as SVG."""
    base = current_app.config["PUBLIC_URL"] or request.host_url
    out = io.BytesIO()
    qr_code(access_url(base, current_app.config["API_TOKEN"])).save(out, kind="svg", scale=4, border=4,
                                                                     xmldecl=False)
    return Response(out.getvalue(), mimetype="image/svg+xml")
