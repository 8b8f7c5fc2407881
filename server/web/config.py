"""Configuration of the service: defaults, then the instance file, then ``SVBRDF_*`` variables, then overrides.

===================  ======================  ==================================================
key                  default                 meaning
===================  ======================  ==================================================
DATA_DIR             ``<instance>/data``     photos, results, SQLite queue and job records
REDIS_URL            None                    Redis for the queue and records (scale-out)
QUEUE_NAME           ``"svbrdf"``            Huey queue name and Redis key prefix
WORKERS              1                       worker threads in the server (embedded mode)
BACKGROUND           True                    start the embedded workers and the janitor
MAX_CONTENT_LENGTH   64 MiB                  largest request body (413 above)
MAX_PIXELS           40 000 000              largest photo, width x height (decompression bombs)
MAX_SESSION_BYTES    4 x MAX_CONTENT_LENGTH  largest unpacked rig session (zip bombs; 413 above)
MAX_SESSION_TEXELS   262 144 (512 x 512)     largest texel grid of a rig session (413 above)
API_TOKEN            None                    if set, REST calls need it (:mod:`server.web.security`);
                                             ``svbrdf serve`` beyond loopback makes one
PUBLIC_URL           None                    the address phones open (the access QR code); None:
                                             the request's own; ``svbrdf serve`` sets the LAN one
MAX_ACTIVE_JOBS      4                       queued or running jobs per client (429 above)
UPLOAD_BYTES_HOUR    2 GiB                   request bodies per client in any hour (429 above)
MIN_FREE_BYTES       1 GiB                   free disk space under DATA_DIR an upload needs (507)
CORS_ORIGINS         ``[]``                  origins allowed to call the API (``["*"]``: any)
JOB_TTL_S            259 200 (3 days)        jobs older than this are deleted
HEARTBEAT_S          5                       seconds between a running job's heartbeats
STALE_S              30                      a job silent this long lost its worker
MAX_ATTEMPTS         2                       runs of a job before a lost worker fails it
JANITOR_S            10                      seconds between janitor passes
CHECK_CONCURRENCY    2                       uploads checked at the same time
SSE_POLL_S           0.25                    how often an event stream looks for changes
SSE_PING_S           15                      keep-alive comment interval of event streams
SSE_MAX_S            300                     an event stream closes after this (clients reconnect)
SERVER_THREADS       32                      request threads of the waitress server
TEXTURE_MAX_SIDE     1024                    long side of the viewer textures (``/textures/``)
THUMBNAIL_MAX_SIDE   256                     long side of the maps' thumbnails (``/thumbnails/``)
CLIENT_DIR           ``<repo>/client_web``   the web client's static files
===================  ======================  ==================================================

Environment variables are the keys prefixed with ``SVBRDF_`` (values parsed
as JSON where they are JSON, e.g. ``SVBRDF_CORS_ORIGINS='["https://app.example"]'``).
The instance file is ``<instance>/config.py`` (Flask's instance folder).
"""

from __future__ import annotations

from pathlib import Path

from server.capture import DEFAULT_MAX_PIXELS, DEFAULT_UPLOAD_LIMIT

ENV_PREFIX = "SVBRDF"

DEFAULTS = {
    "DATA_DIR": None,
    "REDIS_URL": None,
    "QUEUE_NAME": "svbrdf",
    "WORKERS": 1,
    "BACKGROUND": True,
    "MAX_CONTENT_LENGTH": DEFAULT_UPLOAD_LIMIT,
    "MAX_PIXELS": DEFAULT_MAX_PIXELS,
    "MAX_SESSION_BYTES": None,
    "MAX_SESSION_TEXELS": 512 * 512,
    "API_TOKEN": None,
    "PUBLIC_URL": None,
    "MAX_ACTIVE_JOBS": 4,
    "UPLOAD_BYTES_HOUR": 2 * 2**30,
    "MIN_FREE_BYTES": 2**30,
    "CORS_ORIGINS": [],
    "JOB_TTL_S": 3 * 24 * 3600,
    "HEARTBEAT_S": 5.0,
    "STALE_S": 30.0,
    "MAX_ATTEMPTS": 2,
    "JANITOR_S": 10.0,
    "CHECK_CONCURRENCY": 2,
    "SSE_POLL_S": 0.25,
    "SSE_PING_S": 15.0,
    "SSE_MAX_S": 300.0,
    "SERVER_THREADS": 32,
    "TEXTURE_MAX_SIDE": 1024,
    "THUMBNAIL_MAX_SIDE": 256,
    "CLIENT_DIR": str(Path(__file__).resolve().parents[2] / "client_web"),
}
"""Default configuration (see the module docstring)."""


def load_config(config, *, instance_path, overrides=None):
    """Fill a Flask ``Config`` in the documented order and check it.

    Parameters
    ----------
    config : flask.Config
        Filled in place.
    instance_path : str or Path
        Flask's instance folder (``config.py`` there is read if present;
        ``DATA_DIR`` defaults to ``data/`` inside it).
    overrides : mapping, optional
        Applied last (tests, command-line options).
    """
    config.from_mapping(DEFAULTS)
    config.from_pyfile(str(Path(instance_path) / "config.py"), silent=True)
    config.from_prefixed_env(ENV_PREFIX)
    if overrides:
        config.from_mapping(overrides)
    if not config["DATA_DIR"]:
        config["DATA_DIR"] = str(Path(instance_path) / "data")
    # absolute, as the process's working directory had it: Flask's send_file reads relative
    # paths against the package folder, not the working directory
    config["DATA_DIR"] = str(Path(config["DATA_DIR"]).resolve())
    origins = config["CORS_ORIGINS"]
    if isinstance(origins, str):
        origins = [o.strip() for o in origins.split(",") if o.strip()]
    if not isinstance(origins, (list, tuple)) or not all(isinstance(o, str) for o in origins):
        raise ValueError(f"CORS_ORIGINS must be a list of origins like 'https://app.example' or '*', got {origins!r}")
    config["CORS_ORIGINS"] = list(origins)
    token = config["API_TOKEN"]
    if token is not None and (not isinstance(token, str) or len(token) < 16):
        raise ValueError("API_TOKEN must be a string of at least 16 characters (or unset)")
    public = config["PUBLIC_URL"]
    if public is not None and not (isinstance(public, str) and public.startswith(("http://", "https://"))):
        raise ValueError(f"PUBLIC_URL must be an http:// or https:// address (or unset), got {public!r}")
    if config["MAX_SESSION_BYTES"] is None and isinstance(config["MAX_CONTENT_LENGTH"], int):
        config["MAX_SESSION_BYTES"] = 4 * config["MAX_CONTENT_LENGTH"]
    for key in ("MAX_CONTENT_LENGTH", "SERVER_THREADS", "MAX_SESSION_BYTES", "MAX_SESSION_TEXELS",
                "MAX_ACTIVE_JOBS", "UPLOAD_BYTES_HOUR"):
        if not isinstance(config[key], int) or config[key] < 1:
            raise ValueError(f"{key} must be a positive int, got {config[key]!r}")
    if not isinstance(config["MIN_FREE_BYTES"], int) or config["MIN_FREE_BYTES"] < 0:
        raise ValueError(f"MIN_FREE_BYTES must be a whole number of bytes (0: no check), got "
                         f"{config['MIN_FREE_BYTES']!r}")
    return config
