"""``svbrdf serve`` and ``svbrdf worker``: the service's subcommands.

``svbrdf serve`` runs the app with waitress (plain HTTP) or, with
``--https``, Werkzeug's threaded server with a self-signed certificate
(waitress has no TLS). Embedded by default: the queue and the job records in
SQLite under the data directory, worker threads inside the server. With
``--redis-url`` the jobs go to Redis and ``svbrdf worker`` processes, on this
or other machines sharing the data directory, run them.

Listening beyond loopback (``--host 0.0.0.0``), the server needs a token:
``API_TOKEN`` if configured, else a random one made at start
(:func:`server.web.access.new_token`); ``--no-token`` opts out, with a
warning. It prints the access URL, the token in its fragment
(:mod:`server.web.access`), for this computer and for each LAN address, and
the QR code of the LAN one, and sets ``PUBLIC_URL`` (unless configured) to
that LAN address for the desktop page's QR code. On loopback only, nothing
changes: no token unless one is configured.
"""

from __future__ import annotations

import logging
import signal
import sys
from pathlib import Path

LOG_FORMAT = "%(asctime)s %(levelname)s %(name)s: %(message)s"


def _positive_int(text):
    try:
        value = int(text)
    except ValueError:
        value = -1
    if value < 0:
        import argparse

        raise argparse.ArgumentTypeError(f"expected a non-negative whole number, got {text!r}")
    return value


def register(subparsers):
    """Add ``serve`` and ``worker`` to the ``svbrdf`` command."""
    p = subparsers.add_parser(
        "serve", help="run the web service: the phone page and the REST API",
        description="Serve the phone web client at / and the REST API at /api/v1/ (OpenAPI document at "
                    "/api/v1/openapi.json). Without --redis-url everything is embedded: the job queue and "
                    "records in SQLite under the data directory, worker threads in this process. More "
                    "settings through SVBRDF_* environment variables (see docs/service.md).")
    p.add_argument("--host", default="127.0.0.1",
                   help="address to listen on (default 127.0.0.1; 0.0.0.0 to reach it from a phone on the LAN)")
    p.add_argument("--port", type=_positive_int, default=8000, help="TCP port (default 8000; 0 picks a free one)")
    p.add_argument("--https", action="store_true",
                   help="serve HTTPS with a generated self-signed certificate (phones allow the camera only "
                        "over HTTPS)")
    p.add_argument("--data-dir", type=Path, help="folder for photos, results and the SQLite queue "
                                                  "(default: instance/data, or SVBRDF_DATA_DIR)")
    p.add_argument("--redis-url", help="Redis URL: queue jobs in Redis for `svbrdf worker` processes")
    p.add_argument("--workers", type=_positive_int,
                   help="worker threads in this process (default 1; ignored with --redis-url)")
    p.add_argument("--no-token", action="store_true",
                   help="beyond loopback, serve without the access token the server otherwise makes at start "
                        "(anyone on the network can then use it)")
    p.set_defaults(run=_serve)

    p = subparsers.add_parser(
        "worker", help="run queued reconstruction jobs from Redis (scale-out)",
        description="Consume the Redis job queue of `svbrdf serve --redis-url URL`. Run as many as you like, "
                    "on machines that share the data directory. Stop with Ctrl-C or SIGTERM; a job "
                    "interrupted that way is taken over by another worker.")
    p.add_argument("--data-dir", type=Path, help="the data directory the server uses (shared)")
    p.add_argument("--redis-url", help="Redis URL (or SVBRDF_REDIS_URL)")
    p.add_argument("--workers", type=_positive_int, help="jobs run at the same time by this process (default 1)")
    p.set_defaults(run=_worker)


def _overrides(args):
    values = {"DATA_DIR": str(args.data_dir) if args.data_dir else None, "REDIS_URL": args.redis_url,
              "WORKERS": args.workers}
    return {k: v for k, v in values.items() if v is not None}


def _interrupt_on_sigterm():
    def handler(signum, frame):
        raise KeyboardInterrupt

    signal.signal(signal.SIGTERM, handler)


def _serve(args):
    from server.web import create_app

    logging.basicConfig(level=logging.INFO, format=LOG_FORMAT)
    app = create_app(_overrides(args))
    jobs = app.extensions["svbrdf.jobs"]
    try:
        _set_token(app.config, args)
        server, port, fingerprint = _make_server(app, args)
        scheme = "https" if args.https else "http"
        local, lan = _addresses(args.host, port, scheme)
        if lan and not app.config["PUBLIC_URL"]:
            app.config["PUBLIC_URL"] = lan[0]
        _banner(app, jobs, args.host, local, lan, fingerprint, no_token=args.no_token)
        _interrupt_on_sigterm()
        try:
            server.run() if hasattr(server, "run") else server.serve_forever()
        except KeyboardInterrupt:
            pass
        finally:
            server.close() if hasattr(server, "close") else server.server_close()
    finally:
        jobs.close()


def _set_token(config, args):
    """The token policy of the module docstring, applied to the app's ``config``."""
    from .access import is_loopback, new_token

    if args.no_token:
        if config["API_TOKEN"]:
            raise ValueError("--no-token conflicts with the configured API_TOKEN (SVBRDF_API_TOKEN or the "
                             "instance config.py): drop one of them")
    elif not config["API_TOKEN"] and not is_loopback(args.host):
        config["API_TOKEN"] = new_token()


def _make_server(app, args):
    if args.https:
        from werkzeug.serving import make_server

        from .tls import ensure_certificate, fingerprint

        cert, key = ensure_certificate(Path(app.config["DATA_DIR"]) / "tls", hosts=[args.host])
        server = make_server(args.host, args.port, app, threaded=True, ssl_context=(str(cert), str(key)))
        return server, server.server_port, fingerprint(cert)
    import waitress

    server = waitress.create_server(app, host=args.host, port=args.port, threads=app.config["SERVER_THREADS"],
                                    max_request_body_size=_waitress_body_limit(app.config["MAX_CONTENT_LENGTH"]),
                                    ident="svbrdf", clear_untrusted_proxy_headers=True)
    return server, server.effective_port, None


def _waitress_body_limit(max_content_length):
    """Waitress's own limit, well above Flask's so that Flask answers oversize uploads with its JSON 413."""
    return max(2 * max_content_length, max_content_length + 16 * 2**20)


def _addresses(host, port, scheme):
    """The server's URL on this computer, and those for other devices (one per LAN address)."""
    from .access import is_loopback
    from .tls import lan_addresses

    wildcard = host in ("0.0.0.0", "::", "")
    shown = "127.0.0.1" if wildcard else f"[{host}]" if ":" in host else host
    local = f"{scheme}://{shown}:{port}/"
    if wildcard:
        return local, [f"{scheme}://{address}:{port}/" for address in lan_addresses()]
    return local, [] if is_loopback(host) else [local]


def _banner(app, jobs, host, local, lan, fingerprint, *, no_token=False):
    from .access import access_url, is_loopback

    settings = jobs.settings
    token = app.config["API_TOKEN"]
    queue = (f"Redis queue at {settings.redis_url} (run `svbrdf worker`)" if settings.redis_url
             else f"embedded SQLite queue, {settings.workers} worker thread(s)")
    lines = [f"svbrdf serve: listening on {local} ({queue}; data in {settings.data_dir})"]
    if token:
        lines.append("  access token required: open the server from one of these addresses, which carry it")
        lines.append(f"  on this computer: {access_url(local, token)}")
    for url in lan:
        lines.append(f"  on a phone on the same network: {access_url(url, token)}")
    if is_loopback(host):
        lines.append("  only this computer can reach it; use --host 0.0.0.0 --https to open it on a phone")
    elif local.startswith("http:"):
        lines.append("  (phones allow the camera only over HTTPS: add --https, or use the photo-upload fallback)")
    if no_token:
        lines.append("  WARNING: --no-token: anyone who can reach this address can upload photos, run jobs "
                     "and download every capture")
    if lan:
        lines += _qr_lines(access_url(app.config["PUBLIC_URL"], token))
    if fingerprint:
        lines.append(f"  self-signed certificate, SHA-256 {fingerprint}: accept it once in the browser")
    lines.append(f"  API: {local}api/v1/ (OpenAPI: /api/v1/openapi.json)"
                 + ("; token required: 'Authorization: Bearer <token>'" if token else ""))
    print("\n".join(lines), flush=True)


def _qr_lines(url):
    """The banner's QR code of ``url``, or a note where the terminal cannot show its block characters."""
    from .access import terminal_qr

    qr = terminal_qr(url)
    try:
        qr.encode(sys.stdout.encoding or "ascii")
    except (UnicodeEncodeError, LookupError):
        return ["  (this terminal cannot show the QR code; the desktop page shows it)"]
    return [f"  or scan this QR code of {url} with the phone's camera:", *qr.rstrip("\n").split("\n")]


def _worker(args):
    from flask import Config, Flask

    from server.jobs import Settings, run_worker

    from .config import load_config

    logging.basicConfig(level=logging.INFO, format=LOG_FORMAT)
    instance = Flask("server.web", instance_relative_config=True).instance_path
    config = load_config(Config(instance), instance_path=instance, overrides=_overrides(args))
    settings = Settings.from_mapping(config)
    if settings.redis_url:
        print(f"svbrdf worker: consuming {settings.redis_url} with {settings.workers} thread(s); data in "
              f"{settings.data_dir}", flush=True)
    run_worker(settings)
