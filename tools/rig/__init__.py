"""The desktop front of the monitor rig (``svbrdf rig app``): a thin layer over :mod:`server.fourier`.

- :mod:`tools.rig.command`: the ``app`` verb and its options (an entry point of ``svbrdf.rig_commands``)
- :mod:`tools.rig.app`: the pygame window and the guided session (:class:`~tools.rig.app.Workflow`)
- :mod:`tools.rig.cameras`: camera backends (simulated, OpenCV, gphoto2, manual)
- :mod:`tools.rig.calibration`: ChArUco intrinsics and poses, emission falloff (OpenCV contrib)

pygame is imported only when a window opens, gphoto2 only by its backend.
"""
