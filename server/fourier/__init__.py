"""The monitor rig (Publication I): patterns, simulator, forward model, solver and session files.

A flat-panel monitor shows windowed Fourier patterns; a camera records their
reflections off the sample; per texel, the recombined complex photos are
samples of the Fourier transform of the projected BRDF slice, which the
solver fits with a Gaussian model whose transform is analytic (the thesis,
chapter 5). No GUI code lives here; ``tools/rig`` is the desktop front.

The one Fourier normalisation
-----------------------------
Everything in this package (patterns, simulator, model) uses the thesis'
continuous transform (eq. 3.40) in *pattern coordinates* x (radians; the
monitor's width spans 2 pi, :mod:`server.fourier.patterns`), without a
2 pi factor in front:

.. math:: \\hat F(\\omega) = \\int_{\\mathbb{R}^2} e^{-i \\omega^T x} F(x)\\, dx,
          \\qquad F(x) = \\frac{1}{(2\\pi)^2} \\int \\hat F(\\omega) e^{i \\omega^T x} d\\omega .

The measurement of frequency omega is exactly :math:`\\hat F(\\omega)` of
the texel's slice F (radiance per unit pattern area), so the DC measurement
is the slice's integral, and a Gaussian
:math:`z\\,e^{-\\frac12 (x - \\mu)^T \\Sigma^{-1} (x - \\mu)}` transforms to
:math:`2\\pi z |\\Sigma|^{1/2} e^{-i \\mu^T \\omega - \\frac12 \\omega^T \\Sigma \\omega}`
(eq. 3.49 for the normalised one). No discrete FFT is used: frequencies are
sparse samples (:data:`~server.fourier.patterns.FREQUENCIES`). Checked by quadrature:

>>> import numpy as np
>>> x1, x2 = np.meshgrid(np.linspace(-8, 8, 801), np.linspace(-8, 8, 801), indexing="ij")
>>> mu, var = np.array([0.3, -0.2]), np.array([0.5, 0.2])
>>> g = np.exp(-0.5 * ((x1 - mu[0]) ** 2 / var[0] + (x2 - mu[1]) ** 2 / var[1]))
>>> w = np.array([2.0, -1.0])
>>> numeric = np.sum(np.exp(-1j * (w[0] * x1 + w[1] * x2)) * g) * 0.02 ** 2
>>> analytic = 2 * np.pi * np.sqrt(var.prod()) * np.exp(-1j * mu @ w - 0.5 * var @ w ** 2)
>>> bool(abs(numeric - analytic) < 1e-9)
True

Public API
----------
- :mod:`~server.fourier.patterns`: :data:`FREQUENCIES`, :func:`pattern_parts`,
  :func:`recombine`, :func:`on_counts`, :func:`binary_frames`, :func:`window_sigma`
- :mod:`~server.fourier.rig`: :class:`Rig`, :class:`Emission`, :func:`default_rig`, :func:`sample_points`
- :mod:`~server.fourier.data`: :class:`Measurements`, :class:`RigDataError`, :func:`check_frequencies`,
  :func:`check_saturation`
- :mod:`~server.fourier.simulate`: :func:`simulate`, :func:`capture`, :func:`simulate_measurements`, and the
  steps of a simulated capture (``part_photos``, ``expose``, ``display_error``, ``off_axis_view``, ``photograph``)
- :mod:`~server.fourier.model`: the forward model: :func:`~server.fourier.model.prepare` (the
  parameter-free part per rig and texel), :func:`~server.fourier.model.predict` and
  :func:`~server.fourier.model.predict_jacobian` (measurements and their Jacobian),
  :func:`~server.fourier.model.lobes` (the specular lobes through the exact slope-to-screen map, with
  analytic derivatives), :func:`~server.fourier.model.specular`, :data:`~server.fourier.model.PARAMS`,
  :data:`~server.fourier.model.BOUNDS`
- :mod:`~server.fourier.solve`: :func:`solve` -> :class:`server.methods.FitResult` (coarse to fine,
  restarts of stuck texels), :data:`STATUS_MESSAGES`, :class:`Priors`
- :mod:`~server.fourier.options`: what the method accepts (its options, JSON Schema)
- :mod:`~server.fourier.method`: the rig as a method of :mod:`server.methods`: :func:`load_session`
  -> :class:`Session`, :func:`fit` -> :class:`server.methods.FitResult`
- :mod:`~server.fourier.session`: session folders (manifest, photos) -> measurements
  (:class:`SessionWriter`, :func:`read_session`), their zip archives for upload
  (:func:`pack_session`, :func:`unpack_session`)
- :mod:`~server.fourier.bench`: the simulator round trip (``svbrdf rig bench``)
- :mod:`~server.fourier.command`: the ``svbrdf rig`` subcommands
- :data:`SAMPLES`: non-stationary test materials (printed label, tape on paper, embossed foil, mix, metal
  stripe, glossy dots)
"""

import lazy_loader as _lazy

__getattr__, __dir__, __all__ = _lazy.attach(__name__, submod_attrs={
    "_priors": ["Priors"],
    "_samples": ["SAMPLES"],
    "data": ["Measurements", "RigDataError", "check_frequencies", "check_saturation"],
    "patterns": ["FREQUENCIES", "binary_frames", "on_counts", "pattern_parts", "recombine", "window_sigma"],
    "rig": ["Emission", "Rig", "default_rig", "sample_points"],
    "simulate": ["capture", "simulate", "simulate_measurements"],
    "solve": ["STATUS_MESSAGES", "solve"],
    "method": ["Session", "fit", "load_session"],
})
