"""Configuration of the job machinery: :class:`Settings` (config keys in capitals, e.g. ``DATA_DIR``)."""

from __future__ import annotations

import dataclasses

from server.capture import DEFAULT_MAX_PIXELS

__all__ = ["Settings"]


@dataclasses.dataclass(frozen=True)
class Settings:
    """Configuration of the job machinery (config keys in capitals, e.g. ``DATA_DIR``).

    Attributes
    ----------
    data_dir : str
        Folder of the photos, results and (embedded mode) the SQLite files.
    redis_url : str or None
        Redis URL: job records and the queue go to Redis, workers are
        ``svbrdf worker`` processes. None: the embedded SQLite default.
    queue_name : str
        Huey queue name and Redis key prefix.
    workers : int
        Worker threads started inside the web server (embedded mode) or by
        ``svbrdf worker``; 0 starts none.
    max_pixels : int
        Largest photo (width x height) decoded; bigger ones are refused.
    heartbeat_s : float
        Seconds between a running job's heartbeats.
    stale_s : float
        A running job without a heartbeat for this long has lost its worker.
    max_attempts : int
        Runs of a job before a lost worker fails it.
    job_ttl_s : float
        Jobs older than this (seconds) are deleted with their files.
    janitor_s : float
        Seconds between janitor passes (reap, cleanup).
    check_concurrency : int
        Uploads decoded and checked at the same time (bounds memory).
    max_session_bytes : int
        Largest unpacked size of an uploaded rig session (bytes; zip bombs).
    max_session_texels : int
        Largest texel grid (rows x cols) of a rig session.
    """

    data_dir: str
    redis_url: str | None = None
    queue_name: str = "svbrdf"
    workers: int = 1
    max_pixels: int = DEFAULT_MAX_PIXELS
    heartbeat_s: float = 5.0
    stale_s: float = 30.0
    max_attempts: int = 2
    job_ttl_s: float = 3 * 24 * 3600.0
    janitor_s: float = 10.0
    check_concurrency: int = 2
    max_session_bytes: int = 256 * 2**20
    max_session_texels: int = 512 * 512

    def __post_init__(self):
        if not self.data_dir:
            raise ValueError("data_dir must be a folder path")
        for name in ("workers", "max_pixels", "max_attempts", "check_concurrency", "max_session_bytes",
                     "max_session_texels"):
            value = getattr(self, name)
            if isinstance(value, bool) or not isinstance(value, int) or value < (0 if name == "workers" else 1):
                raise ValueError(f"{name} must be a {'non-negative' if name == 'workers' else 'positive'} int, "
                                 f"got {value!r}")
        for name in ("heartbeat_s", "stale_s", "job_ttl_s", "janitor_s"):
            value = getattr(self, name)
            if isinstance(value, bool) or not isinstance(value, (int, float)) or not value > 0:
                raise ValueError(f"{name} must be a positive number of seconds, got {value!r}")
        if self.stale_s <= self.heartbeat_s:
            raise ValueError(f"stale_s ({self.stale_s}) must exceed heartbeat_s ({self.heartbeat_s})")

    @classmethod
    def from_mapping(cls, config):
        """Settings from a mapping with capitalised keys (a Flask config); missing keys keep defaults."""
        values = {}
        for field in dataclasses.fields(cls):
            key = field.name.upper()
            if key in config and config[key] is not None or field.name == "data_dir":
                values[field.name] = config.get(key)
        if values.get("redis_url") == "":
            values["redis_url"] = None
        return cls(**values)
