"""Serving the phone web client (``client_web/``, static files, no build step) at ``/``."""

from __future__ import annotations

from pathlib import Path

from flask import Blueprint, current_app, send_from_directory

from .errors import api_error

bp = Blueprint("client", __name__)


def _folder():
    folder = Path(current_app.config["CLIENT_DIR"])
    if not (folder / "index.html").is_file():
        api_error(404, "client_missing", f"The web client is not installed ({folder} has no index.html); "
                                         "the API is at /api/v1/.")
    return folder


@bp.get("/")
def index():
    """The capture page."""
    return send_from_directory(_folder(), "index.html", max_age=0)


@bp.get("/<path:name>")
def asset(name):
    """A file of the client (scripts, styles, icons); nothing outside its folder."""
    if name.startswith("api/"):
        api_error(404, "not_found", "No such API endpoint; see /api/v1/openapi.json.")
    return send_from_directory(_folder(), name, max_age=0)
