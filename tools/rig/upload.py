"""``svbrdf rig upload``: send a session to a server, follow its solve, download the result.

:func:`upload_session` zips a session folder (:func:`server.fourier.session.pack_session`), posts it to
the service's ``POST /api/v1/rig-sessions`` as multipart form data, follows the job's event stream
(``text/event-stream``) with a progress bar on stderr, and downloads the job's ``result.zip``. The
client is the standard library's HTTP (:mod:`urllib.request`): nothing of :mod:`server.web` is
imported. Every failure (bad arguments, a refused upload, a failed solve, a lost connection) is a
one-line :class:`ValueError`.
"""

from __future__ import annotations

import io
import json
import os
import pathlib
import secrets
import sys
import urllib.error
import urllib.request

from server.command_line import check_output_file

UPLOAD_TIMEOUT_S = 600
"""Seconds the upload may take (the server reads and checks the session before it answers)."""

EVENTS_TIMEOUT_S = 120
"""Seconds without a byte from the event stream before the upload gives up (the server pings every 15 s)."""


def upload_session(session, server, *, token=None, output=None, options=None):
    """Upload a rig session, wait for the server's solve and write its result zip.

    Parameters
    ----------
    session : str or path-like
        A session folder (``session.json`` + ``photos/``, what ``svbrdf rig app`` records), or a zip of one.
    server : str
        The server's base URL, e.g. ``http://192.168.1.20:8000`` (a trailing slash is ignored).
    token : str, optional
        The server's API token, sent as a bearer token.
    output : str or path-like, optional
        The result zip to write (``.zip``); default ``SESSION-result.zip`` beside the session.
    options : str, optional
        Solver options as the text of a JSON object, passed on to the server as is.

    Returns
    -------
    pathlib.Path
        The result zip written.

    Raises
    ------
    ValueError
        A missing session, ``options`` that is not a JSON object or a bad ``output`` (all before anything is
        read or sent); the server's refusal, a failed solve or a lost connection, with the server's message.
    """
    from tqdm import tqdm

    from server.fourier.session import pack_session, upload_advice

    session = pathlib.Path(session)
    if not session.exists():
        raise ValueError(f"session {session} does not exist")
    if options is not None:
        try:
            parsed = json.loads(options)
        except ValueError:
            parsed = None
        if not isinstance(parsed, dict):
            raise ValueError(f"--options must be a JSON object, got {options!r}")
    output = check_output_file(output or session.with_name(session.stem + "-result.zip"), (".zip",),
                               name="-o/--output")
    if session.is_dir():
        archive = io.BytesIO()
        pack_session(session, archive)
        archive = archive.getvalue()
    else:
        archive = session.read_bytes()
    advice = upload_advice(len(archive))
    if advice:
        print(f"warning: {advice}", file=sys.stderr, flush=True)
    base = server.rstrip("/")
    headers = {"Authorization": f"Bearer {token}"} if token else {}
    body, content_type = _multipart({"options": options} if options is not None else {},
                                    {"session": (session.stem + ".zip", archive, "application/zip")})
    job = _request(base + "/api/v1/rig-sessions", data=body, headers={**headers, "Content-Type": content_type})
    print(f"job {job['id']}: {base}{job['links']['self']}", flush=True)
    bar = tqdm(total=100, desc="fourier", unit="%", file=sys.stderr,
               bar_format="{desc}: {percentage:3.0f}%|{bar}| {elapsed} {postfix}")
    try:
        while job["state"] not in ("succeeded", "failed"):
            job = _follow_events(base + job["links"]["events"], headers, job, bar)
    finally:
        bar.close()
    if job["state"] == "failed":
        raise ValueError(f"the server could not solve the session ({job['error']['code']}): {job['error']['message']}")
    data = _request(base + job["links"]["zip"], headers=headers, raw=True)
    output.parent.mkdir(parents=True, exist_ok=True)
    partial = output.with_name(output.name + ".part")
    partial.write_bytes(data)
    os.replace(partial, output)
    for warning in job["warnings"]:
        print(f"warning: {warning['message']}")
    print(f"job {job['id']} succeeded in {job['timings'].get('total_s', 0):.1f} s; wrote {output}")
    return output


def _multipart(fields, files):
    """A multipart/form-data body and its content type: ``fields`` name -> text, ``files`` name -> (file name,
    bytes, type)."""
    boundary = secrets.token_hex(16)
    parts = [f'--{boundary}\r\nContent-Disposition: form-data; name="{name}"\r\n\r\n{value}\r\n'.encode()
             for name, value in fields.items()]
    for name, (filename, data, media_type) in files.items():
        parts.append(f'--{boundary}\r\nContent-Disposition: form-data; name="{name}"; filename="{filename}"\r\n'
                     f"Content-Type: {media_type}\r\n\r\n".encode() + data + b"\r\n")
    parts.append(f"--{boundary}--\r\n".encode())
    return b"".join(parts), f"multipart/form-data; boundary={boundary}"


def _request(url, *, data=None, headers=None, raw=False):
    """One API call: the JSON answer (or the bytes with ``raw``); the server's error message as a ValueError."""
    try:
        with urllib.request.urlopen(urllib.request.Request(url, data=data, headers=headers or {}),
                                    timeout=UPLOAD_TIMEOUT_S) as response:
            body = response.read()
    except urllib.error.HTTPError as error:
        raise ValueError(f"the server refused it ({_error_text(error)})") from None
    except OSError as error:
        raise ValueError(f"cannot reach {url}: {getattr(error, 'reason', error)}") from None
    return body if raw else json.loads(body)


def _error_text(error):
    """``CODE error_code: message`` from the server's JSON error body, else the HTTP status and reason."""
    try:
        detail = json.loads(error.read())["error"]
        return f"{error.code} {detail['code']}: {detail['message']}"
    except (ValueError, KeyError, TypeError):
        return f"{error.code} {error.reason}"


def _follow_events(url, headers, job, bar):
    """Read the job's event stream until it ends; update the bar; return the last job seen."""
    try:
        with urllib.request.urlopen(urllib.request.Request(url, headers={**headers, "Accept": "text/event-stream"}),
                                    timeout=EVENTS_TIMEOUT_S) as stream:
            event, data = None, []
            for raw in stream:
                line = raw.decode("utf-8").rstrip("\r\n")
                if line.startswith("event:"):
                    event = line[6:].strip()
                elif line.startswith("data:"):
                    data.append(line[5:].strip())
                elif line == "" and data:
                    if event == "gone":
                        raise ValueError(f"job {job['id']} was deleted on the server")
                    if event == "job":
                        job = json.loads("\n".join(data))
                        bar.n = round(100 * job["progress"])
                        bar.set_postfix_str(job["stage"])
                    event, data = None, []
    except urllib.error.HTTPError as error:
        raise ValueError(f"the server refused the event stream ({_error_text(error)})") from None
    except OSError as error:
        raise ValueError(f"lost the connection to the server while job {job['id']} ran: "
                         f"{getattr(error, 'reason', error)}") from None
    return job


__all__ = ["EVENTS_TIMEOUT_S", "UPLOAD_TIMEOUT_S", "upload_session"]
