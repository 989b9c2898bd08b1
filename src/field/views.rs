//! Folders of views (a camera grid of PNG images), read and written.
//!
//! The camera grid is the sampling plane and the pixels are the directions:
//! camera row `RR` is `x1`, camera column `CC` is `x2`, and pixel row `y`,
//! column `x` is `d1 = y`, `d2 = x` (crate docs). Three namings are read:
//!
//! | naming | example | grid position |
//! |---|---|---|
//! | lfw / `../shared/data` | `view_03_07.png` | row 3, column 7 |
//! | Stanford archive | `out_03_07_-780.13_1058.39.png` | row 3, column 7 |
//! | HCI benchmark | `input_Cam030.png` | row-major 9 x 9: row 3, column 3 |
//!
//! Other files in the folder are ignored; mixing namings is an error. The
//! grid is the bounding box of the indices found and must be complete. PNGs
//! may be 8- or 16-bit gray, RGB or RGBA (1, 3 or 4 channels; palette images
//! are expanded to RGB/RGBA), all with the same size, type and channels.
//! The geometry is [`Geometry::default_for`](super::Geometry::default_for)
//! the dims: PNG files carry no camera spacing.
//!
//! Export writes `view_RR_CC.png` (indices zero-padded to at least two
//! digits), so export then import is the identity for u8 and u16 fields.

use super::{checked_len, LightField, SampleType, Samples};
use crate::error::{Error, Result};
use image::codecs::png::{CompressionType, FilterType, PngDecoder, PngEncoder};
use image::{ColorType, ExtendedColorType, ImageDecoder, ImageEncoder};
use rayon::prelude::*;
use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

/// Side of the HCI benchmark's camera grid (`input_Cam000.png` .. `input_Cam080.png`).
pub const HCI_GRID: usize = 9;

/// Which naming a view file follows.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
enum Naming {
    Lfw,
    Stanford,
    Hci,
}

impl Naming {
    fn describe(self) -> &'static str {
        match self {
            Naming::Lfw => "view_RR_CC.png",
            Naming::Stanford => "out_RR_CC_*.png",
            Naming::Hci => "input_CamNNN.png",
        }
    }
    /// The file name we expect for a missing view (a pattern for Stanford).
    fn expected_name(self, r: usize, c: usize) -> String {
        match self {
            Naming::Lfw => format!("view_{r:02}_{c:02}.png"),
            Naming::Stanford => format!("out_{r:02}_{c:02}_*.png"),
            Naming::Hci => format!("input_Cam{:03}.png", r * HCI_GRID + c),
        }
    }
}

fn parse_index(s: &str) -> Option<usize> {
    if s.is_empty() || s.len() > 6 || !s.bytes().all(|b| b.is_ascii_digit()) {
        return None;
    }
    s.parse().ok()
}

/// Grid position of a file name, or `None` when it is not a view file.
fn classify(name: &str) -> Option<(Naming, usize, usize)> {
    let stem = name
        .strip_suffix(".png")
        .or_else(|| name.strip_suffix(".PNG"))?;
    if let Some(rest) = stem.strip_prefix("view_") {
        let (r, c) = rest.split_once('_')?;
        return Some((Naming::Lfw, parse_index(r)?, parse_index(c)?));
    }
    if let Some(rest) = stem.strip_prefix("out_") {
        let mut it = rest.splitn(3, '_');
        let r = parse_index(it.next()?)?;
        let c = parse_index(it.next()?)?;
        return Some((Naming::Stanford, r, c));
    }
    if let Some(rest) = stem.strip_prefix("input_Cam") {
        let i = parse_index(rest)?;
        return Some((Naming::Hci, i / HCI_GRID, i % HCI_GRID));
    }
    None
}

/// Sorted view files of a folder as a complete grid: `files[r * cols + c]`.
fn scan(dir: &Path) -> Result<(usize, usize, Vec<PathBuf>)> {
    let rd = std::fs::read_dir(dir).map_err(|e| Error::io(dir, e))?;
    let mut naming: Option<Naming> = None;
    let mut found: BTreeMap<(usize, usize), PathBuf> = BTreeMap::new();
    for entry in rd {
        let entry = entry.map_err(|e| Error::io(dir, e))?;
        let name = entry.file_name();
        let Some(name) = name.to_str() else { continue };
        let Some((n, r, c)) = classify(name) else {
            continue;
        };
        let path = entry.path();
        match naming {
            None => naming = Some(n),
            Some(m) if m != n => {
                return Err(Error::View {
                    path,
                    what: format!(
                        "mixes the {} naming with {} in the same folder",
                        n.describe(),
                        m.describe()
                    ),
                })
            }
            _ => {}
        }
        if let Some(other) = found.insert((r, c), path.clone()) {
            return Err(Error::View {
                path,
                what: format!("same grid position ({r}, {c}) as {}", other.display()),
            });
        }
    }
    let Some(naming) = naming else {
        return Err(Error::View {
            path: dir.to_path_buf(),
            what: "no view files (view_RR_CC.png, out_RR_CC_*.png or input_CamNNN.png)".into(),
        });
    };
    let (r0, r1, c0, c1) = if naming == Naming::Hci {
        // The HCI grid is fixed: all 81 cameras must be there.
        if let Some(((r, c), p)) = found.iter().find(|((r, _), _)| *r >= HCI_GRID) {
            return Err(Error::View {
                path: p.clone(),
                what: format!(
                    "camera {} is outside the {HCI_GRID}x{HCI_GRID} HCI grid",
                    r * HCI_GRID + c
                ),
            });
        }
        (0, HCI_GRID - 1, 0, HCI_GRID - 1)
    } else {
        let r0 = found.keys().map(|k| k.0).min().unwrap_or(0);
        let r1 = found.keys().map(|k| k.0).max().unwrap_or(0);
        let c0 = found.keys().map(|k| k.1).min().unwrap_or(0);
        let c1 = found.keys().map(|k| k.1).max().unwrap_or(0);
        (r0, r1, c0, c1)
    };
    let (rows, cols) = (r1 - r0 + 1, c1 - c0 + 1);
    let mut files = Vec::with_capacity(found.len().min(rows * cols));
    for r in r0..=r1 {
        for c in c0..=c1 {
            match found.remove(&(r, c)) {
                Some(p) => files.push(p),
                None => {
                    return Err(Error::View {
                        path: dir.join(naming.expected_name(r, c)),
                        what: format!(
                            "missing: the views found span rows {r0}..={r1} and columns \
                             {c0}..={c1}, so the grid is not complete"
                        ),
                    })
                }
            }
        }
    }
    Ok((rows, cols, files))
}

/// What one PNG holds: size, channels, sample type.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
struct ViewFormat {
    width: usize,
    height: usize,
    channels: usize,
    ty: SampleType,
}

fn view_err(path: &Path, what: impl std::fmt::Display) -> Error {
    Error::View {
        path: path.to_path_buf(),
        what: what.to_string(),
    }
}

fn open_png(path: &Path) -> Result<(PngDecoder<std::io::BufReader<std::fs::File>>, ViewFormat)> {
    let f = std::fs::File::open(path).map_err(|e| Error::io(path, e))?;
    let dec = PngDecoder::with_limits(std::io::BufReader::new(f), image::Limits::default())
        .map_err(|e| view_err(path, e))?;
    let (w, h) = dec.dimensions();
    let (channels, ty) = match dec.color_type() {
        ColorType::L8 => (1, SampleType::U8),
        ColorType::Rgb8 => (3, SampleType::U8),
        ColorType::Rgba8 => (4, SampleType::U8),
        ColorType::L16 => (1, SampleType::U16),
        ColorType::Rgb16 => (3, SampleType::U16),
        ColorType::Rgba16 => (4, SampleType::U16),
        other => {
            return Err(view_err(
                path,
                format!("unsupported PNG colour type {other:?} (use gray, RGB or RGBA)"),
            ))
        }
    };
    Ok((
        dec,
        ViewFormat {
            width: w as usize,
            height: h as usize,
            channels,
            ty,
        },
    ))
}

/// Decodes one PNG into `out` (one view), checking it has format `want`.
fn decode_into(path: &Path, want: ViewFormat, out: ViewSlice<'_>) -> Result<()> {
    let (dec, fmt) = open_png(path)?;
    if fmt != want {
        return Err(view_err(
            path,
            format!(
                "is {}x{} with {} channel(s) of {:?}, but the first view is {}x{} with {} of {:?}",
                fmt.width,
                fmt.height,
                fmt.channels,
                fmt.ty,
                want.width,
                want.height,
                want.channels,
                want.ty
            ),
        ));
    }
    match out {
        ViewSlice::U8(buf) => dec.read_image(buf).map_err(|e| view_err(path, e)),
        ViewSlice::U16(buf) => {
            let mut bytes = super::memory::try_vec(
                "bytes of a 16-bit view (memory budget)",
                buf.len() * 2,
                0u8,
            )
            .map_err(|e| view_err(path, e))?;
            dec.read_image(&mut bytes).map_err(|e| view_err(path, e))?;
            // image hands 16-bit samples over in native byte order.
            for (d, s) in buf.iter_mut().zip(bytes.chunks_exact(2)) {
                *d = u16::from_ne_bytes([s[0], s[1]]);
            }
            Ok(())
        }
    }
}

enum ViewSlice<'a> {
    U8(&'a mut [u8]),
    U16(&'a mut [u16]),
}

/// Reads a folder of views (any of the three namings) into a light field
/// of dims `[rows, cols, height, width]`, decoding the views in parallel.
pub fn read(dir: &Path) -> Result<LightField> {
    let (rows, cols, files) = scan(dir)?;
    let Some(first_file) = files.first() else {
        return Err(view_err(dir, "no view files"));
    };
    let (_, first) = open_png(first_file)?;
    let dims = [rows, cols, first.height, first.width];
    let n = checked_len(dims, first.channels).map_err(|e| view_err(first_file, e))?;
    let n = usize::try_from(n).map_err(|_| view_err(first_file, "light field too large"))?;
    let view_len = first.width * first.height * first.channels;
    // The declared size of every view (they must all match the first)
    // and their total, against the budget before anything is decoded.
    const WHAT: &str = "bytes of the views (memory budget)";
    let elem = first.ty.bytes() as u64;
    super::memory::check(WHAT, (view_len as u64).checked_mul(elem))
        .and_then(|_| super::memory::check(WHAT, (n as u64).checked_mul(elem)))
        .map_err(|e| view_err(first_file, e))?;
    let samples = match first.ty {
        SampleType::U8 => {
            let mut v =
                super::memory::try_vec(WHAT, n, 0u8).map_err(|e| view_err(first_file, e))?;
            v.par_chunks_mut(view_len)
                .zip(files.par_iter())
                .try_for_each(|(buf, p)| decode_into(p, first, ViewSlice::U8(buf)))?;
            Samples::U8(v)
        }
        _ => {
            let mut v =
                super::memory::try_vec(WHAT, n, 0u16).map_err(|e| view_err(first_file, e))?;
            v.par_chunks_mut(view_len)
                .zip(files.par_iter())
                .try_for_each(|(buf, p)| decode_into(p, first, ViewSlice::U16(buf)))?;
            Samples::U16(v)
        }
    };
    LightField::new(dims, first.channels, samples)
}

/// The file name of view `(x1, x2)` in a grid with `dims[0] x dims[1]` views.
pub fn view_name(dims: [usize; 4], x1: usize, x2: usize) -> String {
    let w = |n: usize| (n.saturating_sub(1)).to_string().len().max(2);
    format!(
        "view_{x1:0w1$}_{x2:0w2$}.png",
        w1 = w(dims[0]),
        w2 = w(dims[1])
    )
}

/// Writes view `(x1, x2)` (camera row, camera column) of `field` as a PNG
/// file. Overwrites `path`; callers check for an existing file.
pub fn export_view(field: &LightField, x1: usize, x2: usize, path: &Path) -> Result<()> {
    let f = std::fs::File::create(path).map_err(|e| Error::io(path, e))?;
    write_view(field, x1, x2, path, f)
}

/// [`export_view`] into the open file `f` (at `path`, for the messages).
fn write_view(
    field: &LightField,
    x1: usize,
    x2: usize,
    path: &Path,
    f: std::fs::File,
) -> Result<()> {
    let mut w = std::io::BufWriter::new(f);
    encode_view(field, x1, x2, &mut w).map_err(|e| match e {
        Error::Io { source, .. } => Error::io(path, source),
        Error::Format { what, .. } => view_err(path, what),
        e => e,
    })?;
    std::io::Write::flush(&mut w).map_err(|e| Error::io(path, e))
}

/// Encodes view `(x1, x2)` (camera row, camera column) of `field` as PNG into `w`.
///
/// u8 fields give 8-bit PNGs and u16 fields 16-bit PNGs, bit-exact. f32
/// fields (whose peak is 1.0) are written as 16-bit PNGs of
/// `round(clamp(v, 0, 1) * 65535)`, which is not lossless.
pub fn encode_view(
    field: &LightField,
    x1: usize,
    x2: usize,
    out: &mut impl std::io::Write,
) -> Result<()> {
    let d = field.dims();
    if x1 >= d[0] || x2 >= d[1] {
        return Err(Error::param(format!(
            "view ({x1}, {x2}) is outside the {}x{} camera grid",
            d[0], d[1]
        )));
    }
    let (w, h, c) = (d[3], d[2], field.channels());
    let (Ok(w32), Ok(h32)) = (u32::try_from(w), u32::try_from(h)) else {
        return Err(Error::param("view too large for PNG"));
    };
    let len = w * h * c;
    let start = field.offset([x1, x2, 0, 0]);
    let color = |eight: bool| match (c, eight) {
        (1, true) => Ok(ExtendedColorType::L8),
        (3, true) => Ok(ExtendedColorType::Rgb8),
        (4, true) => Ok(ExtendedColorType::Rgba8),
        (1, false) => Ok(ExtendedColorType::L16),
        (3, false) => Ok(ExtendedColorType::Rgb16),
        (4, false) => Ok(ExtendedColorType::Rgba16),
        _ => Err(Error::param(format!(
            "{c} channels cannot be written as PNG"
        ))),
    };
    let (bytes, ct) = match field.samples() {
        Samples::U8(v) => (v[start..start + len].to_vec(), color(true)?),
        Samples::U16(v) => (
            v[start..start + len]
                .iter()
                .flat_map(|x| x.to_ne_bytes())
                .collect(),
            color(false)?,
        ),
        Samples::F32(v) => (
            v[start..start + len]
                .iter()
                .flat_map(|x| ((x.clamp(0.0, 1.0) * 65535.0).round() as u16).to_ne_bytes())
                .collect(),
            color(false)?,
        ),
    };
    // Fast compression: views are intermediate files, and this is several
    // times faster than the default at a few percent more bytes.
    PngEncoder::new_with_quality(out, CompressionType::Fast, FilterType::Adaptive)
        .write_image(&bytes, w32, h32, ct)
        .map_err(|e| match e {
            image::ImageError::IoError(e) => Error::from(e),
            e => Error::format(0, e.to_string()),
        })
}

/// Writes every view of `field` into `dir` as `view_RR_CC.png`, in
/// parallel. Without `force`, fails with [`Error::Exists`] before writing
/// anything if any of those files exists; with `force`, only regular files
/// are replaced ([`super::check_output`]).
///
/// A folder under the name `dir` is always complete: when `dir` does not
/// exist (or is an empty folder), the views are written into a temporary
/// folder beside it ([`super::output::Temp`]) renamed to `dir` at the end;
/// into an existing folder, each view is written through a temporary file
/// and a rename, so no truncated PNG is ever under a view's name.
pub fn export_views(field: &LightField, dir: &Path, force: bool) -> Result<()> {
    export_views_with(field, dir, force, &|_| {})
}

/// [`export_views`], calling `tick(n)` as `n` more views are written.
pub fn export_views_with(
    field: &LightField,
    dir: &Path,
    force: bool,
    tick: &(dyn Fn(u64) + Sync),
) -> Result<()> {
    use super::output::Temp;
    let fresh = match std::fs::symlink_metadata(dir) {
        Err(e) if e.kind() == std::io::ErrorKind::NotFound => true,
        Err(e) => return Err(Error::io(dir, e)),
        // An empty folder is replaced by the rename; `.` or `..` is not.
        Ok(m) if m.is_dir() && dir.file_name().is_some() => std::fs::read_dir(dir)
            .map_err(|e| Error::io(dir, e))?
            .next()
            .is_none(),
        Ok(_) => false,
    };
    let d = field.dims();
    let names: Vec<(usize, usize, String)> = (0..d[0])
        .flat_map(|r| (0..d[1]).map(move |c| (r, c)))
        .map(|(r, c)| (r, c, view_name(d, r, c)))
        .collect();
    if fresh {
        if let Some(parent) = dir.parent().filter(|p| !p.as_os_str().is_empty()) {
            std::fs::create_dir_all(parent).map_err(|e| Error::io(parent, e))?;
        }
        super::output::remove_stale_temp_folders(dir);
        let tmp = Temp::folder(dir)?;
        names.par_iter().try_for_each(|(r, c, name)| {
            let (path, f) = tmp.create_in(name)?;
            write_view(field, *r, *c, &path, f)?;
            tick(1);
            Ok::<(), Error>(())
        })?;
        return tmp.commit(dir);
    }
    if !std::fs::metadata(dir).is_ok_and(|m| m.is_dir()) {
        return Err(Error::io(
            dir,
            std::io::Error::new(
                std::io::ErrorKind::AlreadyExists,
                "is not a folder: the views are written into a folder (an .npy output is one file)",
            ),
        ));
    }
    let jobs: Vec<(usize, usize, PathBuf)> = names
        .into_iter()
        .map(|(r, c, n)| (r, c, dir.join(n)))
        .collect();
    for (_, _, p) in &jobs {
        super::check_output(p, force)?;
    }
    jobs.par_iter().try_for_each(|(r, c, p)| {
        super::output::remove_stale_temps(p);
        let (tmp, f) = Temp::file(p)?;
        write_view(field, *r, *c, tmp.path(), f)?;
        tmp.commit(p)?;
        tick(1);
        Ok(())
    })
}
