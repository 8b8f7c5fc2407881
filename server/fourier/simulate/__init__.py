"""The rig simulator: measurements by brute-force integration of the renderer's BRDF over the monitor.

This is the ground truth the solver is tested against; it shares nothing with
the solver's Gaussian model (:mod:`server.fourier.model`) except the rig
geometry. A simulated session takes the steps a real one takes:

- :func:`simulate` (``_noise_free.py``): the noise-free complex measurements
  and the window-only (DC) image of every texel, the image formation
  integral (``_integrand.py``) evaluated by a graded Filon quadrature
  (``_quadrature.py``);
- :func:`display_error` (``_display.py``): the change of every part photo
  from showing the parts as timed binary frames (frame dither, pixel hold);
- :func:`part_photos`, :func:`expose` and :func:`capture` (``_photos.py``):
  the four part photos of each frequency, camera noise and clipping, and
  their recombination as the rig software does it;
- :func:`off_axis_view` and :func:`photograph` (``_camera.py``): a
  perspective camera's view of the texel grid, for a session photographed
  off axis;
- :func:`simulate_measurements` (``_measurements.py``): all of it, a ready
  :class:`~server.fourier.data.Measurements`.
"""

from ._camera import off_axis_view, photograph
from ._display import display_error
from ._measurements import simulate_measurements
from ._noise_free import simulate
from ._photos import capture, expose, part_photos

__all__ = ["capture", "display_error", "expose", "off_axis_view", "part_photos", "photograph", "simulate",
           "simulate_measurements"]
