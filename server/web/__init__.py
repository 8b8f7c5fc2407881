"""The web service: the REST API under ``/api/v1/`` and the phone client at ``/``.

::

    from server.web import create_app
    app = create_app({"DATA_DIR": "data"})      # embedded: SQLite queue, worker thread in-process

``svbrdf serve`` runs it (waitress; ``--https`` with a generated self-signed
certificate); for production behind a reverse proxy:
``waitress-serve --threads 32 --call server.web:create_app`` with the
configuration in ``SVBRDF_*`` variables (:mod:`server.web.config`). One
blueprint per resource: :mod:`.meta_api`, :mod:`.checks_api`, :mod:`.jobs_api`, :mod:`.rig_api`
(rig-session uploads, which become jobs), :mod:`.access` (the access
cookie and QR code), :mod:`.client`; errors in :mod:`.errors`,
token/CORS/headers in :mod:`.security`, per-client limits and the free-space
check in :mod:`.quotas`, the OpenAPI description in :mod:`.openapi`.
"""

from __future__ import annotations

import atexit

from flask import Flask

from server.jobs import Jobs, Settings

from . import access, checks_api, client, errors, jobs_api, meta_api, quotas, rig_api, security
from .config import load_config

__all__ = ["create_app"]


def create_app(test_config=None):
    """Build the Flask app.

    Parameters
    ----------
    test_config : mapping, optional
        Configuration applied over the defaults, the instance ``config.py``
        and the ``SVBRDF_*`` environment (tests, command-line options). See
        :mod:`server.web.config` for the keys.

    Returns
    -------
    flask.Flask
        With ``app.extensions["svbrdf.jobs"]`` the :class:`server.jobs.Jobs`
        of the configuration. With ``BACKGROUND`` (default), the embedded
        worker threads (no Redis URL) and the janitor are running.
    """
    app = Flask(__name__, instance_relative_config=True, static_folder=None)
    load_config(app.config, instance_path=app.instance_path, overrides=test_config)
    app.json.sort_keys = False
    init_jobs(app)
    errors.init_app(app)
    security.init_app(app)
    quotas.init_app(app)
    app.register_blueprint(meta_api.bp)
    app.register_blueprint(checks_api.bp)
    app.register_blueprint(jobs_api.bp)
    app.register_blueprint(rig_api.bp)
    app.register_blueprint(access.bp)
    app.register_blueprint(client.bp)
    return app


def init_jobs(app):
    """Create the app's :class:`~server.jobs.Jobs`; start its threads when ``BACKGROUND`` is set."""
    jobs = Jobs(Settings.from_mapping(app.config))
    app.extensions["svbrdf.jobs"] = jobs
    if app.config["BACKGROUND"]:
        if not jobs.settings.redis_url:
            jobs.start_workers()
        jobs.start_janitor()
        atexit.register(jobs.close)
