"""Type stubs for lfw (the compiled module lfw._lfw)."""

import os
from typing import Any, Dict, Optional, Tuple, Union, overload

import numpy as np
import numpy.typing as npt

__version__: str

_Path = Union[str, "os.PathLike[str]"]
_FieldSource = Union[npt.NDArray[Any], _Path]
"""An array (N1, N2, N3, N4[, C]) of uint8/uint16/float32, a .npy file, a
folder of views, or "synth:SCENE[@N1,N2,N3,N4]"."""

class LfwError(Exception):
    """An error from lfw: bad input, a damaged stream, a bad bench. The
    message is the library's (the same the `lfw` command prints)."""

class Stream:
    """An opened .lfw stream, or a prefix of one (see `lfw.open`)."""

    @property
    def shape(self) -> Tuple[int, int, int, int, int]:
        """(N1, N2, N3, N4, C)."""
    @property
    def dtype(self) -> str:
        """NumPy dtype name of the samples: "uint8", "uint16" or "float32"."""
    @property
    def header(self) -> Dict[str, Any]:
        """The stream header (formats/lfw.md §3) as a dict."""
    @property
    def usage(self) -> Dict[str, Any]:
        """What the decoder used: bytes, chunks, nodes, complete, ..."""
    @property
    def nbytes(self) -> int:
        """Bytes this object was opened on (the prefix length)."""
    def to_bytes(self) -> bytes:
        """The stream bytes this object decodes."""
    def decode(self) -> npt.NDArray[Any]:
        """The whole field, shape (N1, N2, N3, N4, C), in the stream's dtype."""
    def region(
        self, lo: Tuple[int, int, int, int], hi: Tuple[int, int, int, int]
    ) -> npt.NDArray[Any]:
        """The box lo..hi (half-open per axis): equal to
        decode()[lo0:hi0, lo1:hi1, lo2:hi2, lo3:hi3]."""
    def sample(self, idx: npt.ArrayLike) -> npt.NDArray[Any]:
        """Point queries: idx is an (N, 4) integer array of sample indices;
        returns (N, C) values equal to decode()[i0, i1, i2, i3]. Raises
        IndexError for an index outside the dims."""
    def prefix(self, nbytes: int) -> "Stream":
        """A new stream object decoding only the first nbytes bytes (every
        complete chunk in them): a coarser field."""
    def __len__(self) -> int: ...

@overload
def encode(
    source: _FieldSource,
    out: None = None,
    *,
    bpp: Optional[float] = None,
    psnr: Optional[float] = None,
    quality: Optional[int] = None,
    step: Optional[float] = None,
    lossless: bool = False,
    wavelet: Optional[str] = None,
    coder: Optional[str] = None,
    layers: int = 1,
    disparity: Optional[Tuple[float, float]] = None,
) -> bytes: ...
@overload
def encode(
    source: _FieldSource,
    out: _Path,
    *,
    bpp: Optional[float] = None,
    psnr: Optional[float] = None,
    quality: Optional[int] = None,
    step: Optional[float] = None,
    lossless: bool = False,
    wavelet: Optional[str] = None,
    coder: Optional[str] = None,
    layers: int = 1,
    disparity: Optional[Tuple[float, float]] = None,
) -> Dict[str, Any]:
    """Encode a light field into a .lfw stream, as `lfw encode` does.

    At most one rate: bpp (bits per 4D sample), psnr (dB over all
    channels), quality (1..100, default 75), step (quantiser step) or
    lossless. wavelet: "haar", "cdf53", "cdf97" or "X1X2,D1D2" (default
    "cdf53,cdf97", "cdf53" when lossless); coder: "embedded" (default),
    "range" or "zstd"; layers: quality layers (version 1 coders);
    disparity: (d1, d2) pixels per view step, (0, 0) for none, None to
    estimate. Returns the stream's bytes when out is None, else writes the
    file and returns the encoder's figures (bytes, bpp, step, ...)."""

def load(source: _FieldSource) -> npt.NDArray[Any]:
    """A light field as an array (N1, N2, N3, N4, C): from a .npy file, a
    folder of views (view_RR_CC.png, Stanford, HCI) or a synthetic scene
    "synth:SCENE[@N1,N2,N3,N4]" (an array is returned as 5D)."""

def open(source: Union[_Path, bytes, bytearray]) -> Stream:
    """Open a .lfw stream from a path or from its bytes."""

def render(
    source: Union[Stream, bytes, _FieldSource],
    bench: _Path,
    *,
    size: Optional[Tuple[int, int]] = None,
    aa: Optional[str] = None,
    aperture: Optional[float] = None,
    aperture_samples: Optional[int] = None,
    focus_disparity: Optional[float] = None,
    focus_depth: Optional[float] = None,
) -> npt.NDArray[Any]:
    """Render an image through an optical bench, as `lfw render` does.

    source: a Stream, a stream's bytes, a .lfw path, or a field (array,
    .npy, view folder, synth: spec). bench: a path to a bench TOML file
    (formats/benches/) or the TOML text. size: (width, height) in pixels;
    aa: "none" or "bilinear"; aperture, aperture_samples: override the
    bench; focus_disparity (px per view step) or focus_depth (world units)
    move the image plane (lfw render --focus-*). Returns (height, width, C),
    uint8 for uint8 sources, else float32 in the source's range."""
