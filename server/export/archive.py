"""``result.zip``: every file of a result folder in one archive.

Members are stored flat under their names relative to the folder, in the
order given, deflate-compressed (PNG and EXR data are already compressed, so
this mostly shrinks the JSON and glTF), with a fixed timestamp so the same
files give the same archive bytes.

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

ZIP_NAME = "result.zip"
_EPOCH = (1980, 1, 1, 0, 0, 0)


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
    path = folder / zip_name
    with zipfile.ZipFile(path, "w", compression=zipfile.ZIP_DEFLATED) as archive:
        for name in names:
            member = pathlib.PurePosixPath(name)
            if member.is_absolute() or ".." in member.parts or not (folder / member).is_file():
                raise ValueError(f"names must be files inside {folder}, got {name!r}")
            info = zipfile.ZipInfo(member.as_posix(), date_time=_EPOCH)
            info.compress_type = zipfile.ZIP_DEFLATED
            info.external_attr = 0o644 << 16
            archive.writestr(info, (folder / member).read_bytes())
    return path
