//! # lfw: a progressive 4D wavelet codec and matrix-optics renderer for light fields
//!
//! After Ahrenberg & Magnor, *Light Field Rendering using Matrix Optics*
//! (WSCG 2006). The pipeline, one module per stage:
//!
//! | stage | module |
//! |---|---|
//! | 4D sample container, importers, exporters | [`field`] |
//! | synthetic scenes (exact ray casting) | [`synth`] |
//! | quality metrics (MSE, PSNR-RGB/Y/YUV) | [`metrics`] |
//! | 4D wavelet transforms (Haar, CDF 5/3, CDF 9/7) | [`transform`] |
//! | hexadeca-tree build, prune, breadth-first order | [`tree`] |
//! | deadzone scalar quantiser | [`quant`] |
//! | the `.lfw` stream: header, chunks, writer, reader | [`stream`] |
//! | point queries, region and whole-field decode | [`decode`] |
//! | ray-space operators and optical benches | [`optics`] |
//! | image formation (eqs. 17-18) | [`render`] |
//!
//! ## Example
//!
//! Encode a small synthetic field, decode the stream and a prefix of it,
//! and check the error; lossless streams decode exactly.
//!
//! ```
//! use lfw::decode::Decoder;
//! use lfw::stream::{encode, EncodeOptions, Rate};
//!
//! // 4 x 4 views of 16 x 16 RGB pixels of the `planes` scene, 8-bit.
//! let field = lfw::field::open("synth:planes@4,4,16,16")?;
//!
//! // Lossy: quantiser step 2 (in 8-bit sample units).
//! let opts = EncodeOptions { rate: Rate::Step(2.0), ..EncodeOptions::default() };
//! let stream = encode(&field, &opts)?;
//! let decoded = Decoder::new(&stream.bytes)?.decode_field()?;
//! let m = lfw::metrics::compare(&field, &decoded)?;
//! assert!(m.psnr_rgb > 33.0, "PSNR {} dB", m.psnr_rgb);
//! // The chroma steps are coarser by design (lfw §3.3): the worst RGB
//! // sample is off by far more than the luma step.
//! assert!(m.max_abs_error <= 40.0, "max error {}", m.max_abs_error);
//!
//! // Any prefix that holds the header decodes, to a coarser field.
//! let prefix = &stream.bytes[..stream.bytes.len() / 2];
//! let coarse = Decoder::new(prefix)?.decode_field()?;
//! assert!(lfw::metrics::compare(&field, &coarse)?.mse >= m.mse);
//!
//! // Lossless (integer CDF 5/3 lifting): the same samples back.
//! let opts = EncodeOptions {
//!     rate: Rate::Lossless,
//!     wavelets: [lfw::transform::Wavelet::Cdf53; 2],
//!     ..EncodeOptions::default()
//! };
//! let exact = Decoder::new(&encode(&field, &opts)?.bytes)?.decode_field()?;
//! assert_eq!(exact.samples(), field.samples());
//! # Ok::<(), lfw::Error>(())
//! ```
//!
//! ## Features
//!
//! `cli` (on by default) builds the `lfw` command line tool and pulls in
//! what only it needs (clap, clap_complete, clap_mangen, indicatif). As a
//! library, depend on `lfw = { default-features = false, .. }`. The types
//! most programs need are re-exported here at the crate root: [`LightField`],
//! [`encode`] with [`EncodeOptions`] and [`Rate`], [`Decoder`], [`Header`],
//! [`Bench`] and [`Frame`]. Python bindings live in `python/` (a crate of
//! their own, `import lfw`).
//!
//! ## Conventions (used everywhere in lfw)
//!
//! **Axes.** A light field is `L(x1, x2, d1, d2)` with `C` channels.
//! Axis 0 is `x1`, axis 1 is `x2` (the sampling plane), axis 2 is `d1`,
//! axis 3 is `d2` (the direction slopes). In each pair the first axis is the
//! *vertical* one (image rows, camera-grid rows) and the second the
//! *horizontal* one (image columns, camera-grid columns).
//! For a camera array `view_RR_CC.png`: `x1 = RR`, `x2 = CC`, and a pixel in
//! row `y`, column `x` of that view is `d1 = y`, `d2 = x`.
//!
//! **Memory layout.** Samples are stored in C order of `(x1, x2, d1, d2, c)`:
//! channels interleaved fastest, then `d2`, `d1`, `x2`, `x1`. This is the
//! NumPy layout of an array of shape `(N1, N2, N3, N4, C)`, so `.npy` files
//! load without reordering; each view (fixed `x1, x2`) is one contiguous
//! row-major image, so view import/export are plain copies; and a lookup of
//! one ray reads its `C` channels from one cache line.
//!
//! **World units and signs.** The sampling plane `Π` has origin `o`, basis
//! `e1` (pointing "down" in a view), `e2` (pointing "right") and normal
//! `n = e1 × e2`, which points from the cameras toward the scene. A ray is
//! `r = [x1, x2, d1, d2, 1]`: it crosses `Π` at `o + x1 e1 + x2 e2` with
//! direction `n + d1 e1 + d2 e2` (paper eq. 3 and the text after eq. 7), so
//! `d` is a slope (dimensionless), not an angle. A sample index `i` on axis
//! `k` maps to world coordinate `lo_k + i * (hi_k - lo_k) / (N_k - 1)`
//! ([`field::Geometry`]): `lo` and `hi` are the coordinates of the *centres*
//! of the first and last samples. For a camera array this means a pixel
//! further down/right in a view looks further down/right (upright images).
//!
//! **3D world frame.** Where a scene or an optical bench needs 3D points,
//! `Π` is the plane `z = 0` with `o = (0, 0, 0)`, `e1 = (1, 0, 0)`,
//! `e2 = (0, 1, 0)`, `n = (0, 0, 1)`. The sample `(x1, x2, d1, d2)` holds
//! the radiance arriving at `(x1, x2, 0)` from the scene along the line
//! through it with direction `(d1, d2, 1)`: the scene lies at `z > 0` and
//! light travels toward `-z`, as into a camera array on `Π` looking at `+z`.
//!
//! **Values.** Samples are `u8`, `u16` or `f32`; every computation sees them
//! as `f32` in the native range (0..=255 for `u8`, 0..=65535 for `u16`).
//! Optics is computed in `f64`.
//!
//! **bpp** always means `8 * bytes / (N1 * N2 * N3 * N4)`: bits per 4D
//! sample (a pixel of a view), over all channels.
#![deny(unsafe_code)]
#![warn(missing_docs)]

pub mod decode;
pub mod error;
pub mod field;
pub mod metrics;
mod open;
pub mod optics;
pub mod quant;
pub mod render;
pub mod stream;
pub mod synth;
pub mod transform;
pub mod tree;

// The types a user needs, at the crate root.
pub use decode::{DecodeOptions, Decoder};
pub use error::{Error, Result};
pub use field::{Geometry, LightField, RaySource, SampleType, Samples};
pub use metrics::Metrics;
pub use open::{open, open_with, Opened};
pub use optics::Bench;
pub use render::Frame;
pub use stream::{encode, EncodeOptions, Encoded, Header, Rate};
pub use transform::Wavelet;
