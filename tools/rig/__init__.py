"""The monitor rig's desktop front (``svbrdf rig app``, ``svbrdf rig upload``), a thin layer over :mod:`server.fourier`.

The wheel installs this folder as the top-level package ``svbrdf_rig`` (pyproject.toml); in the source
tree it is also ``tools.rig``. Its modules import each other relatively, so either name works.

- :mod:`.command`: the ``app`` and ``upload`` verbs and their options (entry points of ``svbrdf.rig_commands``)
- :mod:`.app`: the pygame window and the guided session (:class:`~.app.Workflow`)
- :mod:`.upload`: the HTTP client that solves a session on a server (:func:`~.upload.upload_session`)
- :mod:`.cameras`: camera backends (simulated, OpenCV, gphoto2, manual)
- :mod:`.calibration`: ChArUco intrinsics and poses, emission falloff (OpenCV contrib)

Imports go one way: command -> app | upload, app -> cameras -> calibration. pygame is imported only
when a window opens, gphoto2 only by its backend.
"""
