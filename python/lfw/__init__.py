"""lfw: a progressive 4D wavelet codec and matrix-optics renderer for light fields.

Arrays are NumPy arrays of shape ``(N1, N2, N3, N4, C)`` (camera rows,
camera columns, pixel rows, pixel columns, channels) in C order, of dtype
uint8, uint16 or float32. See ``lfw.encode``, ``lfw.open`` and ``lfw.render``.
"""

from ._lfw import LfwError, Stream, __version__, encode, load, open, render

__all__ = ["LfwError", "Stream", "encode", "load", "open", "render", "__version__"]
