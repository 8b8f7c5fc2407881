"""The test-only stand-in of ``multiflash``, registered as ``fake_multiflash`` (2 to 12 flash photos, the
no-flash guide optional): the fast maps of :mod:`web_fake_method` with a coverage picture
(``coverage.png``), as ``multiflash`` writes one."""

import functools

from web_fake_method import fit as _fake_fit

fit = functools.partial(_fake_fit, coverage=True)
