//! The stream header (lfw §3).

use crate::error::{Error, Result};
use crate::field::{Geometry, SampleType};
use crate::stream::Limits;
use crate::transform::{DisparityMap, Side, Wavelet};
use crate::tree::Layout;
use byteorder::{ByteOrder, LittleEndian as LE};

/// The 8 magic bytes that open every `.lfw` stream (lfw §3).
pub const MAGIC: [u8; 8] = *b"\x89LFW\r\n\x1a\n";
/// Major version of tree streams (lfw §4-§5); a reader rejects major
/// versions other than this and [`VERSION_MAJOR_EMBEDDED`].
pub const VERSION_MAJOR: u16 = 1;
/// Major version of embedded block streams (lfw §9), written with
/// [`Coder::Embedded`].
pub const VERSION_MAJOR_EMBEDDED: u16 = 2;
/// Minor version of streams that use no 1.1 feature: readers accept any
/// minor version of their major one and skip header bytes they do not know.
pub const VERSION_MINOR: u16 = 0;
/// Minor version of streams that use a 1.1 feature (a view shear, bytes
/// 61-62), so that a 1.0 reader, which would ignore it, is told.
pub const VERSION_MINOR_SHEAR: u16 = 1;
/// Minor version of streams with disparity-compensated lifting (byte 63 =
/// 1, lfw §3.6), which a 1.0 or 1.1 reader would decode wrongly.
pub const VERSION_MINOR_DISPARITY: u16 = 2;
/// Minor version of 1.x streams whose disparity map has one-sided blocks
/// (lfw §3.6), which a 1.2 reader refuses (its map extension is longer).
pub const VERSION_MINOR_SIDES: u16 = 3;
/// Minor version of 2.x streams whose disparity map has one-sided blocks.
pub const VERSION_MINOR_SIDES_EMBEDDED: u16 = 1;
/// Minor version of 2.x streams in the hybrid order (byte 63 bits 4-7,
/// lfw §3.6), which a 2.0 or 2.1 reader refuses (an unknown byte 63).
pub const VERSION_MINOR_HYBRID: u16 = 2;
/// Minor version of 2.x streams whose disparity map frames are range coded
/// ([`crate::stream::mapcode`], lfw §3.6 "Map frames"), which a 2.2 reader
/// would hand to zstd and refuse. Written with every 2.x map; the order and
/// sides of 2.1 and 2.2 are read as there.
pub const VERSION_MINOR_MAP_CODED: u16 = 3;
/// Minor version of 2.x streams whose deeper camera levels read their
/// disparity map warped to the views they predict (lfw §3.6 "Deeper
/// levels", byte 63 alignment 3), which a 2.3 reader refuses (an unknown
/// byte 63). Written with every 2.x map; the frames are those of 2.3.
pub const VERSION_MINOR_MAP_WARPED: u16 = 4;
/// Minor version of 2.x streams with per-view gains (lfw §3.7, mode
/// byte 3, which a 2.4 reader refuses as an unknown mode).
pub const VERSION_MINOR_GAINS: u16 = 5;
/// A per-view gain code `v` is the gain `v / GAIN_ONE` (lfw §3.7).
pub const GAIN_ONE: f32 = 32768.0;
/// Units of [`Header::disparity`]: eighths of a pixel.
pub const DISPARITY_UNIT: f64 = 0.125;
/// Smallest block side of a disparity map (lfw §3.6).
pub const MIN_MAP_BLOCK: usize = 4;
/// Most blocks of a disparity map (lfw §3.6).
pub const MAX_MAP_BLOCKS: usize = 1 << 14;
/// Header length of version 1.0, in bytes.
pub const HEADER_LEN: usize = 144;

/// The colour transform applied before the wavelet (lfw §3.2).
#[derive(Clone, Copy, Debug, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum Colour {
    /// Channels coded as they are.
    None,
    /// Reversible YCoCg-R on the first three channels (lossless mode).
    YcocgR,
    /// Orthonormal luma/chroma rotation on the first three channels (lossy mode).
    Orthonormal,
    /// BT.601 full-range YCbCr on the first three channels (lossy mode).
    Ycbcr601,
}

/// How coefficients are coded (lfw §3.3).
#[derive(Clone, Copy, Debug, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Mode {
    /// Float transform, deadzone quantiser.
    Lossy,
    /// [`Mode::Lossy`] with a step per subband: the channel step divided by
    /// the subband's synthesis weight (lfw §3.3).
    LossyWeighted,
    /// Integer transform, no quantisation: exact.
    Lossless,
}

/// How chunk payloads code the node records (header byte 38, lfw §4.2).
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Coder {
    /// Id 0: one zstd frame of the raw records (lfw §4.2).
    #[default]
    Zstd,
    /// Id 1: the adaptive binary range coder of
    /// [`crate::stream::entropy::encode_nodes`] (lfw §4.2a).
    Range,
    /// Id 2: code-blocks in bit-planes, in quality layers by
    /// rate-distortion slope: a version 2 stream (lfw §9).
    Embedded,
}

impl Coder {
    /// The id stored in the header.
    pub fn id(self) -> u8 {
        match self {
            Coder::Zstd => 0,
            Coder::Range => 1,
            Coder::Embedded => 2,
        }
    }
}

/// Everything a decoder needs before the first chunk.
#[derive(Clone, Debug, PartialEq, serde::Serialize)]
pub struct Header {
    /// Minor version of the stream (the major one is [`VERSION_MAJOR`]).
    pub version_minor: u16,
    /// Samples per axis.
    pub dims: [usize; 4],
    /// Channels, 1..=4.
    pub channels: usize,
    /// Type of the original samples.
    pub sample_type: SampleType,
    /// Colour transform.
    pub colour: Colour,
    /// Lossy or lossless.
    pub mode: Mode,
    /// Wavelet on the axis pairs `[x1x2, d1d2]`.
    pub wavelets: [Wavelet; 2],
    /// Coder of the chunk payloads (lfw §4.2).
    pub coder: Coder,
    /// Levels of the pyramid (the root's level).
    pub levels: usize,
    /// Reconstruction offset of the quantiser.
    pub offset: f32,
    /// Quantiser step per channel (1.0 in lossless mode); with quality
    /// layers the step of layer 0, halved by each later layer (lfw §4.4).
    pub steps: [f32; 4],
    /// View shear `[s1, s2]` (lfw §3.5): the stored field is the original
    /// with view `(i1, i2)` shifted circularly by `s1 (i1 - N1/2)` pixels
    /// on `d1` and `s2 (i2 - N2/2)` on `d2`; `[0, 0]` is no shear.
    pub shear: [i8; 2],
    /// Disparity `[δ1, δ2]` of the compensated lifting along the camera
    /// axes (lfw §3.6), in eighths of a pixel per view step ([`DISPARITY_UNIT`]);
    /// `[0, 0]` is plain lifting. Stored in bytes 61-62 with byte 63 = 1, so
    /// a stream has a shear or a disparity, never both.
    pub disparity: [i8; 2],
    /// A disparity per block instead (byte 63 = 2, lfw §3.6): values in
    /// eighths of a pixel, stored in the header extension at byte 140.
    pub disparity_map: Option<DisparityMap>,
    /// Compensated streams only: the camera levels transformed first, on
    /// whole views, before the 4D pyramid takes the camera low block
    /// ([`DisparityMap::camera_levels`], lfw §3.6). 0 is the 4D pyramid;
    /// camera first (byte 63 bit 2) reads as the camera grid's level
    /// count (at least 1); a hybrid count in between is byte 63 bits 4-7
    /// (version 2.2).
    pub camera_levels: usize,
    /// Version 2 streams in the camera-first or hybrid order: each
    /// position's subband weight is that of the order (byte 63 bit 3, lfw
    /// §3.6; [`crate::quant::PositionWeights`]), separable on the camera
    /// levels done on whole views.
    pub separable_weights: bool,
    /// Version 2 lossy streams only: per view `(i1, i2)` (index `i1 N2 +
    /// i2`) the gain code `g` of lfw §3.7: the samples were divided by
    /// `g / GAIN_ONE` before centring and the decoder multiplies them back.
    /// Empty when the views need none (mode byte 2).
    pub view_gains: Vec<u16>,
    /// Placement in ray space.
    pub geometry: Geometry,
    /// Nodes in the whole stream.
    pub total_nodes: u64,
    /// Chunks in the whole stream.
    pub total_chunks: u64,
    /// Length of the header in bytes (where the first chunk starts).
    pub len: usize,
    /// Quality layers (header byte 60, lfw §4.4): 1 for a single tree;
    /// `K > 1` for `K` trees of bit-plane refinements, coarse step first.
    pub layers: usize,
}

impl Header {
    /// The major version: 2 for an embedded stream (lfw §9), else 1.
    pub fn version_major(&self) -> u16 {
        if self.coder == Coder::Embedded {
            VERSION_MAJOR_EMBEDDED
        } else {
            VERSION_MAJOR
        }
    }

    /// Whether this is a version 2 stream of code-blocks (lfw §9).
    pub fn embedded(&self) -> bool {
        self.coder == Coder::Embedded
    }

    /// Whether every sample is one chain of nodes (lfw §6.2): a
    /// single-layer version 1 Haar tree, what the chunk-lazy, memory-mapped
    /// and incremental readers walk.
    pub fn chain_readable(&self) -> bool {
        !self.embedded() && self.layers <= 1 && self.wavelets == [Wavelet::Haar; 2]
    }

    /// The wavelet per axis, as the transform takes it.
    pub fn axis_wavelets(&self) -> [Wavelet; 4] {
        let [a, b] = self.wavelets;
        [a, a, b, b]
    }

    /// The disparity of the compensated lifting (`None` for plain
    /// lifting), as [`crate::transform::forward_f32_compensated`] and
    /// [`crate::transform::forward_i32_compensated`] take it:
    /// the block map, or the global disparity as one block.
    pub fn disparity(&self) -> Option<DisparityMap> {
        let mut m = match &self.disparity_map {
            Some(m) => m.clone(),
            None if self.disparity != [0, 0] => {
                DisparityMap::uniform(self.dims, self.disparity.map(|v| v as f64 * DISPARITY_UNIT))
            }
            None => return None,
        };
        m.camera_levels = self.camera_levels;
        Some(m)
    }

    /// The `camera_levels` of [`crate::quant::PositionWeights`] for this
    /// stream: its order's with byte 63 bit 3, else the 4D table's.
    pub fn weight_levels(&self) -> usize {
        if self.separable_weights {
            self.camera_levels
        } else {
            0
        }
    }

    /// The per-view gains of lfw §3.7 as factors (`g / GAIN_ONE`), in the
    /// order of [`Header::view_gains`]; empty when the stream has none.
    pub fn gains(&self) -> Vec<f32> {
        self.view_gains
            .iter()
            .map(|&g| g as f32 / GAIN_ONE)
            .collect()
    }

    /// The minor version a version 2 header's features need (lfw §9.1): 5
    /// with per-view gains, 4 with a disparity map (its frames range coded,
    /// read warped at the deeper levels, sides or not), 2 in the hybrid
    /// order with one disparity, else 0.
    pub fn embedded_minor(&self) -> u16 {
        let lc = crate::transform::levels([self.dims[0], self.dims[1], 1, 1]);
        if !self.view_gains.is_empty() {
            VERSION_MINOR_GAINS
        } else if let Some(m) = &self.disparity_map {
            if m.warped {
                VERSION_MINOR_MAP_WARPED
            } else {
                VERSION_MINOR_MAP_CODED
            }
        } else if self.camera_levels > 0 && self.camera_levels < lc {
            VERSION_MINOR_HYBRID
        } else {
            0
        }
    }

    /// Whether a stream of this major (`v2`) and minor version codes its
    /// map frames with the range coder (lfw §3.6 "Map frames") or zstd.
    fn map_frames_coded(v2: bool, minor: u16) -> bool {
        v2 && minor >= VERSION_MINOR_MAP_CODED
    }

    /// Whether the stream uses disparity-compensated lifting (lfw §3.6).
    pub fn compensated(&self) -> bool {
        self.disparity != [0, 0] || self.disparity_map.is_some()
    }

    /// The header extension of a disparity map (lfw §3.6): block, rows,
    /// columns, the zstd frame's length and the frame of both maps in
    /// eighths; then, with one-sided blocks, the length and frame of the
    /// side codes.
    fn map_extension(m: &DisparityMap, coded: bool) -> Vec<u8> {
        let v: Vec<i8> =
            m.px.iter()
                .flatten()
                .map(|&d| (d as f64 / DISPARITY_UNIT).round().clamp(-128.0, 127.0) as i8)
                .collect();
        let n = m.rows * m.cols;
        // Compressing a few KiB in memory cannot fail; an empty frame would
        // be rejected by the reader, not misread.
        let zstd = |raw: &[u8]| zstd::bulk::compress(raw, 19).unwrap_or_default();
        let z = if coded {
            crate::stream::mapcode::encode_values([&v[..n], &v[n..]], m.rows, m.cols)
        } else {
            zstd(&v.iter().map(|&x| x as u8).collect::<Vec<u8>>())
        };
        let mut b = Vec::with_capacity(10 + z.len());
        for v in [m.block, m.rows, m.cols] {
            b.extend_from_slice(&(v as u16).to_le_bytes());
        }
        b.extend_from_slice(&(z.len() as u32).to_le_bytes());
        b.extend_from_slice(&z);
        if m.sides.iter().any(|v| !v.is_empty()) {
            let n = m.rows * m.cols;
            let codes: Vec<u8> = m
                .sides
                .iter()
                .flat_map(|v| (0..n).map(|b| v.get(b).map_or(0, |s| s.code())))
                .collect();
            let z = if coded {
                crate::stream::mapcode::encode_sides([&codes[..n], &codes[n..]], m.rows, m.cols)
            } else {
                zstd(&codes)
            };
            b.extend_from_slice(&(z.len() as u32).to_le_bytes());
            b.extend_from_slice(&z);
        }
        b
    }

    /// Parses the map extension `ext` (bytes 140 to the CRC) for `dims`.
    fn parse_map(ext: &[u8], dims: [usize; 4], coded: bool) -> Result<DisparityMap> {
        let bad = |what: &str| Error::format(140, format!("disparity map: {what}"));
        if ext.len() < 10 {
            return Err(bad("extension too short"));
        }
        let u16_at = |o: usize| LE::read_u16(&ext[o..o + 2]) as usize;
        let (block, rows, cols) = (u16_at(0), u16_at(2), u16_at(4));
        let zlen = u32_at(ext, 6) as usize;
        if block < MIN_MAP_BLOCK
            || rows != dims[2].div_ceil(block)
            || cols != dims[3].div_ceil(block)
            || rows * cols > MAX_MAP_BLOCKS
        {
            return Err(bad("grid does not fit the views"));
        }
        // The disparities' frame, then optionally the sides' (u32 length
        // and frame): nothing else may follow.
        let rest = ext.len().checked_sub(10 + zlen);
        let side_frame = match rest {
            Some(0) => None,
            Some(r) if r >= 4 => {
                let slen = u32_at(ext, 10 + zlen) as usize;
                if r != 4 + slen {
                    return Err(bad("sides frame length disagrees with the header length"));
                }
                Some(&ext[14 + zlen..])
            }
            _ => return Err(bad("frame length disagrees with the header length")),
        };
        let n = 2 * rows * cols;
        // At most `n` values come out of a frame, whatever it claims.
        let inflate = |frame: &[u8]| -> Result<Vec<u8>> {
            let mut raw = Vec::with_capacity(n);
            zstd::stream::read::Decoder::with_buffer(frame)
                .and_then(|d| {
                    std::io::Read::read_to_end(&mut std::io::Read::take(d, n as u64 + 1), &mut raw)
                })
                .map_err(|e| bad(&format!("zstd: {e}")))?;
            if raw.len() != n {
                return Err(bad("wrong number of values"));
            }
            Ok(raw)
        };
        let raw = if coded {
            let [a, b] = crate::stream::mapcode::decode_values(&ext[10..10 + zlen], rows, cols)?;
            a.into_iter().chain(b).map(|v| v as u8).collect()
        } else {
            inflate(&ext[10..10 + zlen])?
        };
        let sides = match side_frame {
            None => [Vec::new(), Vec::new()],
            Some(f) => {
                let codes = if coded {
                    let [a, b] = crate::stream::mapcode::decode_sides(f, rows, cols)?;
                    [a, b].concat()
                } else {
                    inflate(f)?
                };
                let v = codes
                    .iter()
                    .map(|&c| Side::from_code(c))
                    .collect::<Option<Vec<Side>>>()
                    .ok_or_else(|| bad("a side code is not 0, 1 or 2"))?;
                [v[..n / 2].to_vec(), v[n / 2..].to_vec()]
            }
        };
        let px = |h: &[u8]| {
            h.iter()
                .map(|&v| (v as i8) as f32 * DISPARITY_UNIT as f32)
                .collect()
        };
        Ok(DisparityMap {
            warped: false,
            block,
            rows,
            cols,
            px: [px(&raw[..n / 2]), px(&raw[n / 2..])],
            camera_levels: 0,
            sides,
        })
    }

    /// The pyramid layout of the dims.
    pub fn layout(&self) -> Layout {
        Layout::new(self.dims)
    }

    /// The value subtracted from samples before the transform (lfw §3.2).
    pub fn centre(&self) -> f32 {
        match self.sample_type {
            SampleType::U8 => 128.0,
            SampleType::U16 => 32768.0,
            SampleType::F32 => 0.5,
        }
    }

    /// Serialises the header (lfw §3.1 table).
    pub fn to_bytes(&self) -> Vec<u8> {
        let mut b = Vec::with_capacity(HEADER_LEN);
        b.extend_from_slice(&MAGIC);
        b.extend_from_slice(&self.version_major().to_le_bytes());
        b.extend_from_slice(&self.version_minor.to_le_bytes());
        b.extend_from_slice(&(HEADER_LEN as u32).to_le_bytes());
        for d in self.dims {
            b.extend_from_slice(&(d as u32).to_le_bytes());
        }
        b.push(self.channels as u8);
        b.push(match self.sample_type {
            SampleType::U8 => 0,
            SampleType::U16 => 1,
            SampleType::F32 => 2,
        });
        b.push(match self.colour {
            Colour::None => 0,
            Colour::YcocgR => 1,
            Colour::Orthonormal => 2,
            Colour::Ycbcr601 => 3,
        });
        b.push(match self.mode {
            Mode::Lossy => 0,
            Mode::Lossless => 1,
            Mode::LossyWeighted if !self.view_gains.is_empty() => 3,
            Mode::LossyWeighted => 2,
        });
        for w in self.wavelets {
            b.push(wavelet_id(w));
        }
        b.push(self.coder.id());
        b.push(self.levels as u8);
        b.extend_from_slice(&self.offset.to_le_bytes());
        // lfw §3.1: the entries of channels c >= C are 0.
        for (c, s) in self.steps.iter().enumerate() {
            let s = if c < self.channels { *s } else { 0.0 };
            b.extend_from_slice(&s.to_le_bytes());
        }
        // Byte 60: 0 for a single layer (what 1.0 streams always held).
        b.push(if self.layers > 1 {
            self.layers as u8
        } else {
            0
        });
        // Bytes 61-63: a view shear (byte 63 = 0), a disparity (byte 63 = 1)
        // or a disparity map in the extension (byte 63 = 2, or 3 read warped).
        let coded = Self::map_frames_coded(self.coder == Coder::Embedded, self.version_minor);
        let ext = self
            .disparity_map
            .as_ref()
            .map(|m| Self::map_extension(m, coded));
        let d = self.dims;
        let lc = crate::transform::levels([d[0], d[1], 1, 1]);
        let order = match self.camera_levels {
            0 => 0,
            h if h >= lc => 4,
            // Fits: a camera axis of at most 2^16 views has 16 levels.
            h => (h as u8) << 4,
        } | if self.separable_weights { 8 } else { 0 };
        if let Some(m) = &self.disparity_map {
            b.extend_from_slice(&[0, 0, if m.warped { 3 } else { 2 } | order]);
        } else if self.disparity != [0, 0] {
            b.extend_from_slice(&self.disparity.map(|v| v as u8));
            b.push(1 | order);
        } else {
            b.extend_from_slice(&self.shear.map(|v| v as u8));
            b.push(0);
        }
        for v in self.geometry.lo.iter().chain(self.geometry.hi.iter()) {
            b.extend_from_slice(&v.to_le_bytes());
        }
        b.extend_from_slice(&self.total_nodes.to_le_bytes());
        b.extend_from_slice(&(self.total_chunks as u32).to_le_bytes());
        if let Some(ext) = ext {
            b.extend_from_slice(&ext);
        }
        // lfw §3.7: the gains close the extension.
        for g in &self.view_gains {
            b.extend_from_slice(&g.to_le_bytes());
        }
        if b.len() + 4 != HEADER_LEN {
            let len = (b.len() + 4) as u32;
            b[12..16].copy_from_slice(&len.to_le_bytes());
        }
        let crc = crc32fast::hash(&b);
        b.extend_from_slice(&crc.to_le_bytes());
        b
    }

    /// Parses and validates a header at the start of `bytes` (lfw §3).
    /// Fewer bytes than the header is [`Error::Truncated`].
    pub fn parse(bytes: &[u8], limits: &Limits) -> Result<Header> {
        let need = |n: usize| -> Result<()> {
            if bytes.len() < n {
                Err(Error::Truncated {
                    offset: 0,
                    needed: n as u64,
                    available: bytes.len() as u64,
                })
            } else {
                Ok(())
            }
        };
        // The magic first, on whatever part of it has arrived: a reader of
        // a pipe learns after 8 bytes that the input is not a stream.
        let m = bytes.len().min(8);
        if bytes[..m] != MAGIC[..m] {
            return Err(Error::format(0, "not an .lfw stream (bad magic)"));
        }
        need(16)?;
        if bytes[..8] != MAGIC {
            return Err(Error::format(0, "not an .lfw stream (bad magic)"));
        }
        let major = LE::read_u16(&bytes[8..10]);
        let minor = LE::read_u16(&bytes[10..12]);
        if major != VERSION_MAJOR && major != VERSION_MAJOR_EMBEDDED {
            return Err(Error::format(
                8,
                format!(
                    "unsupported .lfw major version {major} (this reader reads \
                     {VERSION_MAJOR} and {VERSION_MAJOR_EMBEDDED})"
                ),
            ));
        }
        let v2 = major == VERSION_MAJOR_EMBEDDED;
        let len = u32_at(bytes, 12) as usize;
        if len < HEADER_LEN || len as u64 > limits.max_header_bytes {
            return Err(Error::format(12, format!("bad header length {len}")));
        }
        need(len)?;
        let crc_at = len - 4;
        let stored = u32_at(bytes, crc_at);
        if crc32fast::hash(&bytes[..crc_at]) != stored {
            return Err(Error::format(crc_at as u64, "header checksum mismatch"));
        }
        let mut dims = [0usize; 4];
        for (k, d) in dims.iter_mut().enumerate() {
            *d = u32_at(bytes, 16 + 4 * k) as usize;
        }
        let channels = bytes[32] as usize;
        let n = crate::field::checked_len(dims, channels)
            .map_err(|e| Error::format(16, format!("bad dims/channels: {e}")))?;
        if n > limits.max_samples {
            return Err(Error::Limit {
                what: "samples",
                value: n,
                limit: limits.max_samples,
            });
        }
        let sample_type = match bytes[33] {
            0 => SampleType::U8,
            1 => SampleType::U16,
            2 => SampleType::F32,
            v => return Err(Error::format(33, format!("unknown sample type {v}"))),
        };
        let colour = match bytes[34] {
            0 => Colour::None,
            1 => Colour::YcocgR,
            2 => Colour::Orthonormal,
            3 => Colour::Ycbcr601,
            v => return Err(Error::format(34, format!("unknown colour transform {v}"))),
        };
        let mode = match bytes[35] {
            0 => Mode::Lossy,
            2 => Mode::LossyWeighted,
            3 if v2 && minor >= VERSION_MINOR_GAINS => Mode::LossyWeighted,
            1 => Mode::Lossless,
            v => return Err(Error::format(35, format!("unknown mode {v}"))),
        };
        // lfw §3.7: the last 2 N1 N2 bytes before the CRC.
        let gain_bytes = if bytes[35] == 3 {
            dims[0]
                .checked_mul(dims[1])
                .and_then(|v| v.checked_mul(2))
                .filter(|&g| g <= crc_at - HEADER_LEN + 4)
                .ok_or_else(|| Error::format(12, "header too short for the view gains"))?
        } else {
            0
        };
        let ext_end = crc_at - gain_bytes;
        let view_gains: Vec<u16> = bytes[ext_end..crc_at]
            .chunks_exact(2)
            .map(LE::read_u16)
            .collect();
        if view_gains.contains(&0) {
            return Err(Error::format(ext_end as u64, "a view gain of 0"));
        }
        let wavelets = [wavelet_from(bytes[36], 36)?, wavelet_from(bytes[37], 37)?];
        let coder = match (bytes[38], v2) {
            (0, false) => Coder::Zstd,
            (1, false) => Coder::Range,
            (2, true) => Coder::Embedded,
            (v, _) => {
                return Err(Error::format(
                    38,
                    format!("unknown entropy coder {v} for major version {major}"),
                ))
            }
        };
        let levels = bytes[39] as usize;
        let layout = Layout::new(dims);
        if levels != layout.levels() {
            return Err(Error::format(
                39,
                format!(
                    "{levels} levels recorded, dims {dims:?} have {}",
                    layout.levels()
                ),
            ));
        }
        let offset = f32_at(bytes, 40);
        if !(0.0..1.0).contains(&offset) {
            return Err(Error::format(
                40,
                format!("bad reconstruction offset {offset}"),
            ));
        }
        let mut steps = [0f32; 4];
        for (c, s) in steps.iter_mut().enumerate() {
            *s = f32_at(bytes, 44 + 4 * c);
            if c < channels && !(s.is_finite() && *s > 0.0) {
                return Err(Error::format(44 + 4 * c as u64, format!("bad step {s}")));
            }
        }
        let mut g = [0f64; 8];
        for (i, v) in g.iter_mut().enumerate() {
            let o = 64 + 8 * i;
            *v = LE::read_f64(&bytes[o..o + 8]);
        }
        let geometry = Geometry {
            lo: [g[0], g[1], g[2], g[3]],
            hi: [g[4], g[5], g[6], g[7]],
        };
        geometry
            .validate(dims)
            .map_err(|e| Error::format(64, e.to_string()))?;
        let layers = if v2 {
            if bytes[60] != 0 {
                return Err(Error::format(60, "byte 60 must be 0 in a version 2 stream"));
            }
            1
        } else {
            crate::stream::layers::parse_count(bytes[60], mode)?
        };
        let pair = [bytes[61] as i8, bytes[62] as i8];
        let mut disparity_map = None;
        let lc = crate::transform::levels([dims[0], dims[1], 1, 1]);
        let hybrid = (bytes[63] >> 4) as usize;
        let camera_levels = if bytes[63] & 4 != 0 {
            lc.max(1)
        } else {
            hybrid
        };
        let separable_weights = bytes[63] & 8 != 0;
        if hybrid > 0 && !(v2 && separable_weights && hybrid < lc) {
            return Err(Error::format(
                63,
                format!(
                    "a hybrid order of {hybrid} camera levels needs a version 2 stream, \
                     byte 63 bit 3 and fewer levels than the camera grid's {lc}"
                ),
            ));
        }
        if separable_weights && !v2 {
            return Err(Error::format(
                63,
                "separable weights (byte 63 bit 3) need a version 2 stream",
            ));
        }
        // The low nibble: the alignment, camera first and the weights; a
        // hybrid count goes with the weights alone.
        let warped = bytes[63] & 3 == 3;
        let known = match bytes[63] & 15 {
            0 | 1 | 2 | 3 | 5 | 6 | 13 | 14 | 15 => hybrid == 0,
            9..=11 => hybrid > 0,
            _ => false,
        } && (!warped || (v2 && minor >= VERSION_MINOR_MAP_WARPED));
        let (shear, disparity) = match bytes[63] & 15 {
            _ if !known => {
                return Err(Error::format(
                    63,
                    format!("unknown view alignment {}", bytes[63]),
                ))
            }
            0 => (pair, [0; 2]),
            _ => {
                // lfw §3.6: compensated lifting is float lifting on CDF camera axes.
                // Lossless mode has already refused 9/7 (checked below too).
                if wavelets[0] == Wavelet::Haar {
                    return Err(Error::format(
                        63,
                        "a disparity needs CDF 5/3 or 9/7 on the camera axes",
                    ));
                }
                if bytes[63] & 3 >= 2 {
                    if pair != [0, 0] {
                        return Err(Error::format(
                            61,
                            "bytes 61-62 must be 0 with a disparity map",
                        ));
                    }
                    let coded = Self::map_frames_coded(v2, minor);
                    let mut m = Self::parse_map(&bytes[140..ext_end], dims, coded)?;
                    m.warped = warped;
                    disparity_map = Some(m);
                }
                ([0; 2], pair)
            }
        };
        let total_nodes = LE::read_u64(&bytes[128..136]);
        // Each layer is a tree of at most the full tree's nodes (lfw §4.4);
        // a version 2 stream counts its blocks here, checked against the
        // dims by the block reader (lfw §9.1).
        if !v2
            && (total_nodes == 0 || total_nodes > layout.full_nodes().saturating_mul(layers as u64))
        {
            return Err(Error::format(128, format!("bad node count {total_nodes}")));
        }
        if total_nodes > limits.max_nodes {
            return Err(Error::Limit {
                what: "nodes",
                value: total_nodes,
                limit: limits.max_nodes,
            });
        }
        let total_chunks = u32_at(bytes, 136) as u64;
        let chunks_ok = if v2 {
            (1..=crate::stream::embedded::MAX_LAYERS).contains(&total_chunks)
        } else {
            total_chunks <= total_nodes
        };
        if total_chunks == 0 || !chunks_ok {
            return Err(Error::format(
                136,
                format!("bad chunk count {total_chunks}"),
            ));
        }
        if mode == Mode::Lossless
            && (sample_type == SampleType::F32
                || wavelets.contains(&Wavelet::Cdf97)
                || matches!(colour, Colour::Orthonormal | Colour::Ycbcr601))
        {
            return Err(Error::format(
                35,
                "lossless mode with a non-reversible setting",
            ));
        }
        if (colour != Colour::None) && channels < 3 {
            return Err(Error::format(34, "colour transform needs 3 channels"));
        }
        Ok(Header {
            version_minor: minor,
            dims,
            channels,
            sample_type,
            colour,
            mode,
            wavelets,
            coder,
            levels,
            offset,
            steps,
            shear,
            disparity,
            disparity_map,
            camera_levels,
            separable_weights,
            view_gains,
            geometry,
            total_nodes,
            total_chunks,
            len,
            layers,
        })
    }
}

fn wavelet_id(w: Wavelet) -> u8 {
    match w {
        Wavelet::Haar => 0,
        Wavelet::Cdf53 => 1,
        Wavelet::Cdf97 => 2,
    }
}

fn wavelet_from(v: u8, at: u64) -> Result<Wavelet> {
    match v {
        0 => Ok(Wavelet::Haar),
        1 => Ok(Wavelet::Cdf53),
        2 => Ok(Wavelet::Cdf97),
        v => Err(Error::format(at, format!("unknown wavelet {v}"))),
    }
}

/// The little-endian `u32` at byte `o` (callers check the length first).
#[inline]
pub(crate) fn u32_at(b: &[u8], o: usize) -> u32 {
    LE::read_u32(&b[o..o + 4])
}

/// The little-endian `f32` at byte `o` (callers check the length first).
#[inline]
fn f32_at(b: &[u8], o: usize) -> f32 {
    LE::read_f32(&b[o..o + 4])
}
