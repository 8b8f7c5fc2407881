"""``result.zip`` and ``result_full.zip``: result files in one archive.

Which files each archive holds is the table's (``in_zip``, ``in_full_zip``
of :data:`server.export.RESULT_FILES`). Members are stored under their names
relative to the folder, in the order given, with a fixed timestamp so the same files give the same archive
bytes. PNG, EXR and GLB members are stored as they are (their data is
compressed already; deflating it again saves about 1 % for seconds of
CPU); the others (JSON, glTF, bin) are deflated.

Examples
--------
>>> import tempfile, pathlib, zipfile
>>> folder = pathlib.Path(tempfile.mkdtemp())
>>> _ = (folder / "a.txt").write_text("a")
>>> zipfile.ZipFile(write_zip(folder, ["a.txt"])).namelist()
['a.txt']
"""

from __future__ import annotations

import pathlib
import zipfile

from ._files import file_name

ZIP_NAME = file_name("zip")
"""The archive of the result folder (the ``zip`` row of :data:`server.export.RESULT_FILES`)."""

FULL_ZIP_NAME = file_name("zip_full")
"""The archive of the maps at the photo's own resolution (export option ``full_resolution``)."""

_EPOCH = (1980, 1, 1, 0, 0, 0)
_STORED = (".png", ".exr", ".glb")


def write_zip(folder, names, *, zip_name=ZIP_NAME):
    """Zip the files ``names`` (relative to ``folder``) into ``folder / zip_name``.

    Parameters
    ----------
    folder : str or Path
    names : sequence of str
        Relative paths of existing files inside ``folder``.
    zip_name : str
        Archive file name.

    Returns
    -------
    Path
        The archive.
    """
    folder = pathlib.Path(folder)
    for name in names:
        member = pathlib.PurePosixPath(name)
        if member.is_absolute() or ".." in member.parts or not (folder / member).is_file():
            raise ValueError(f"names must be files inside {folder}, got {name!r}")
    return write_members(folder / zip_name, ((name, lambda name=name: (folder / name).read_bytes())
                                             for name in names))


def write_members(path, members):
    """Write an archive from ``(name, data)`` pairs, one member at a time.

    Parameters
    ----------
    path : str or Path
        The archive to write.
    members : iterable of (str, callable)
        Member name (relative POSIX path) and a function returning its
        bytes, called when the member is written, so that only one member's
        data is held at a time.

    Returns
    -------
    Path
        ``path``.
    """
    path = pathlib.Path(path)
    with zipfile.ZipFile(path, "w") as archive:
        for name, data in members:
            member = pathlib.PurePosixPath(name)
            if member.is_absolute() or ".." in member.parts or not member.parts:
                raise ValueError(f"member names must be relative paths, got {name!r}")
            info = zipfile.ZipInfo(member.as_posix(), date_time=_EPOCH)
            info.compress_type = zipfile.ZIP_STORED if member.suffix in _STORED else zipfile.ZIP_DEFLATED
            info.external_attr = 0o644 << 16
            archive.writestr(info, data())
    return path
