"""Limits per client, and the free-space check, on the API's uploads.

A ``before_request`` hook, after the token check, refuses an upload before
its body is read:

=====================  ======  ========================  =====================================
setting                status  ``code``                  refused
=====================  ======  ========================  =====================================
``MAX_ACTIVE_JOBS``    429     ``too_many_jobs``         a new job while the client has that
                                                         many queued or running
``UPLOAD_BYTES_HOUR``  429     ``upload_quota``          more request bytes (every ``POST``
                                                         body) than that in the last hour
``MIN_FREE_BYTES``     507     ``insufficient_storage``  a new job while the data folder's
                                                         disk has less free space than that
=====================  ======  ========================  =====================================

The 429 answers carry ``Retry-After`` (seconds; also ``retry_after_s`` in the
body). A client is its remote address (:func:`client_key`): the token is
shared by every device the access URL was given to, so it does not tell
them apart (behind a reverse proxy every client has the proxy's address: raise
the limits, or limit at the proxy). Jobs are counted from the job records (every server and worker
of a deployment sees the same); upload bytes are counted in this process,
so behind several servers each allows the hourly amount. Both are checked
when a request starts, so two uploads sent at the same moment may both pass.
"""

from __future__ import annotations

import collections
import math
import shutil
import threading
import time

from flask import current_app, request

from server.jobs import eta_s

from .errors import error_response

JOB_ENDPOINTS = {"jobs.create_job", "rig.create_rig_session"}
"""The endpoints that create a job (and store its upload under ``DATA_DIR``)."""

WINDOW_S = 3600.0
"""The span of ``UPLOAD_BYTES_HOUR``."""

JOB_RETRY_S = 30
"""``Retry-After`` of ``too_many_jobs`` when none of the client's jobs has an estimated end."""


def client_key():
    """Who the request comes from, for the limits: its remote address."""
    return request.remote_addr or "unknown"


def free_bytes(path):
    """Free bytes on the disk that holds ``path`` (``shutil.disk_usage``)."""
    return shutil.disk_usage(path).free


class UploadLedger:
    """The request bytes each client sent in the last :data:`WINDOW_S` seconds (thread-safe, in memory)."""

    def __init__(self):
        self._lock = threading.Lock()
        self._sent = collections.defaultdict(collections.deque)

    def admit(self, client, size, limit, now=None):
        """Record ``size`` bytes of ``client`` if they fit under ``limit``; else the seconds until they would.

        Returns
        -------
        float or None
            None when admitted (and recorded), else how long until enough
            of the client's earlier uploads leave the window.
        """
        now = time.time() if now is None else now
        with self._lock:
            sent = self._sent[client]
            while sent and sent[0][0] <= now - WINDOW_S:
                sent.popleft()
            used = sum(n for _, n in sent)
            if used + size <= limit:
                sent.append((now, size))
                return None
            for at, n in sent:
                used -= n
                if used + size <= limit:
                    return at + WINDOW_S - now
            return WINDOW_S


def _too_many(code, message, retry_s, **extra):
    retry = max(1, math.ceil(retry_s))
    response = error_response(429, code, message, retry_after_s=retry, **extra)
    response.headers["Retry-After"] = str(retry)
    return response


def check_quotas():
    """``before_request``: the free-space check and the per-client limits (see the module docstring)."""
    if request.method != "POST" or not request.path.startswith("/api/"):
        return None
    config = current_app.config
    client = client_key()
    if request.endpoint in JOB_ENDPOINTS:
        free = free_bytes(config["DATA_DIR"])
        if free < config["MIN_FREE_BYTES"]:
            return error_response(507, "insufficient_storage",
                                  f"The server's disk is nearly full ({free / 2**20:.0f} MB free; it keeps "
                                  f"{config['MIN_FREE_BYTES'] / 2**20:.0f} MB free), so it takes no new "
                                  "captures now. Ask whoever runs the server to free some space, or delete "
                                  "old captures.")
        active = current_app.extensions["svbrdf.jobs"].active(client)
        limit = config["MAX_ACTIVE_JOBS"]
        if len(active) >= limit:
            ends = [eta for eta in map(eta_s, active) if eta is not None]
            return _too_many("too_many_jobs", f"You have {len(active)} captures waiting or running on this "
                                              f"server, the most it takes from one device ({limit}). Wait for "
                                              "one to finish, then send this one again.",
                             min(ends) if ends else JOB_RETRY_S, limit=limit)
    size = request.content_length or 0
    limit = config["UPLOAD_BYTES_HOUR"]
    retry = current_app.extensions["svbrdf.uploads"].admit(client, size, limit)
    if retry is not None:
        return _too_many("upload_quota", f"This device has sent more than this server takes in an hour "
                                         f"({limit / 2**20:.0f} MB). Try again later.", retry, limit=limit)
    return None


def init_app(app):
    """Register the checks (after :func:`server.web.security.init_app`, so unauthorised requests count nothing)."""
    app.extensions["svbrdf.uploads"] = UploadLedger()
    app.before_request(check_quotas)
