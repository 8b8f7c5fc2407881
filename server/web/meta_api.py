"""The service's own resources: ``/api/v1/`` (index), ``/health``, ``/methods``, ``/openapi.json``."""

from __future__ import annotations

from flask import Blueprint, current_app, url_for

from server import __version__
from server.jobs import default_method, method_catalogue

from .openapi import openapi_document

bp = Blueprint("meta", __name__, url_prefix="/api/v1")


@bp.get("/")
def index():
    """Version and the entry points of the API."""
    return {"service": "svbrdf", "version": __version__,
            "links": {"jobs": url_for("jobs.create_job"), "methods": url_for("meta.methods"),
                      "health": url_for("meta.health"), "openapi": url_for("meta.openapi")}}


@bp.get("/health")
def health():
    """Liveness: the job store answers. Open without the API token."""
    jobs = current_app.extensions["svbrdf.jobs"]
    jobs.store.get("0" * 24)
    return {"status": "ok", "version": __version__, "backend": jobs.backend,
            "token_required": bool(current_app.config["API_TOKEN"])}


@bp.get("/methods")
def methods():
    """The reconstruction methods installed on this server, and the default."""
    return {"methods": method_catalogue(), "default": default_method()}


@bp.get("/openapi.json")
def openapi():
    """The OpenAPI 3.0 description of this API."""
    config = current_app.config
    return openapi_document(token=bool(config["API_TOKEN"]), max_bytes=config["MAX_CONTENT_LENGTH"],
                            session_bytes=config["MAX_SESSION_BYTES"], session_texels=config["MAX_SESSION_TEXELS"])
