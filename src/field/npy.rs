//! NumPy `.npy` files (format versions 1.0, 2.0 and 3.0), read and written.
//!
//! A light field is stored as a C-order array of shape `(N1, N2, N3, N4, C)`
//! (or `(N1, N2, N3, N4)` for one channel), dtype `u1`, `<u2` or `<f4`:
//! exactly the in-memory layout of [`LightField`], so reading and writing
//! are plain copies. Load it in Python with `np.load("field.npy")`.
//!
//! Big-endian data and `fortran_order: True` are rejected with a clear
//! error rather than silently reordered: `np.ascontiguousarray(a)` and
//! `a.astype('<u2')` fix them on the Python side.
//!
//! A `.npy` file has no place for the ray-space [`Geometry`]: [`read`]
//! gives [`Geometry::default_for`] the dims. [`save`] writes a non-default
//! geometry beside the file (see [`geometry_sidecar`]) and [`read`] picks
//! that sidecar up again.
//!
//! The parser [`parse`] works on a byte slice and checks the header's shape
//! against [`checked_len`] and against the bytes actually present before
//! it allocates anything.

use super::{checked_len, Geometry, LightField, Samples};
use crate::error::{Error, Result};
use std::io::Write;
use std::path::{Path, PathBuf};

const MAGIC: &[u8; 6] = b"\x93NUMPY";
/// Headers longer than this are refused (NumPy itself caps them at 10000).
const MAX_HEADER: usize = 1 << 16;

/// Whether `bytes` starts with the `.npy` magic string.
pub fn is_npy(bytes: &[u8]) -> bool {
    bytes.starts_with(MAGIC)
}

/// Element type of a `.npy` array as lfw understands it.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
enum Dtype {
    U1,
    U2,
    F4,
}

/// The parsed header: dtype, shape, and where the data starts.
#[derive(Debug)]
struct Header {
    dtype: Dtype,
    shape: Vec<u64>,
    data_offset: usize,
}

/// Parses a whole `.npy` file held in memory.
pub fn parse(bytes: &[u8]) -> Result<LightField> {
    let h = parse_header(bytes)?;
    let (dims, channels) = dims_of_shape(&h.shape)?;
    let n = checked_len(dims, channels)?;
    let elem = match h.dtype {
        Dtype::U1 => 1u64,
        Dtype::U2 => 2,
        Dtype::F4 => 4,
    };
    let needed = n * elem;
    let available = (bytes.len() - h.data_offset) as u64;
    if available < needed {
        return Err(Error::Truncated {
            offset: h.data_offset as u64,
            needed,
            available,
        });
    }
    if available > needed {
        return Err(Error::format(
            h.data_offset as u64 + needed,
            format!(
                "{} bytes after the array data (shape {:?})",
                available - needed,
                h.shape
            ),
        ));
    }
    let data = &bytes[h.data_offset..];
    super::memory::check("bytes of the .npy samples (memory budget)", Some(needed))?;
    let samples = match h.dtype {
        Dtype::U1 => Samples::U8(data.to_vec()),
        Dtype::U2 => Samples::U16(
            data.chunks_exact(2)
                .map(|b| u16::from_le_bytes([b[0], b[1]]))
                .collect(),
        ),
        Dtype::F4 => Samples::F32(
            data.chunks_exact(4)
                .map(|b| f32::from_le_bytes([b[0], b[1], b[2], b[3]]))
                .collect(),
        ),
    };
    LightField::new(dims, channels, samples)
}

/// Reads a `.npy` file, and its geometry sidecar when there is one.
pub fn read(path: &Path) -> Result<LightField> {
    let bytes = std::fs::read(path).map_err(|e| Error::io(path, e))?;
    let lf = parse(&bytes).map_err(|e| match e {
        Error::Format { offset, what } => {
            Error::format(offset, format!("{}: {what}", path.display()))
        }
        other => other,
    })?;
    let side = geometry_sidecar(path);
    if side.exists() {
        let text = std::fs::read_to_string(&side).map_err(|e| Error::io(&side, e))?;
        let g: Geometry = serde_json::from_str(&text).map_err(|e| Error::View {
            path: side.clone(),
            what: format!("bad geometry sidecar: {e}"),
        })?;
        return lf.with_geometry(g);
    }
    Ok(lf)
}

/// The geometry sidecar of a `.npy` file: `foo.npy` -> `foo.geometry.json`,
/// holding `{"lo":[x1,x2,d1,d2],"hi":[...]}` (see [`Geometry`]). [`save`]
/// writes it only when the geometry differs from [`Geometry::default_for`].
pub fn geometry_sidecar(path: &Path) -> PathBuf {
    path.with_extension("geometry.json")
}

/// Writes `field` as a `.npy` array to `w` (format 1.0, little-endian, C order).
pub fn write(field: &LightField, w: &mut impl Write) -> Result<()> {
    let d = field.dims();
    let descr = match field.samples() {
        Samples::U8(_) => "|u1",
        Samples::U16(_) => "<u2",
        Samples::F32(_) => "<f4",
    };
    let shape = if field.channels() == 1 {
        format!("({}, {}, {}, {})", d[0], d[1], d[2], d[3])
    } else {
        format!(
            "({}, {}, {}, {}, {})",
            d[0],
            d[1],
            d[2],
            d[3],
            field.channels()
        )
    };
    let mut header = format!("{{'descr': '{descr}', 'fortran_order': False, 'shape': {shape}, }}");
    // Pad so magic + version + length + header + '\n' is a multiple of 64.
    let unpadded = MAGIC.len() + 2 + 2 + header.len() + 1;
    header.push_str(&" ".repeat((64 - unpadded % 64) % 64));
    header.push('\n');
    w.write_all(MAGIC)?;
    w.write_all(&[1, 0])?;
    w.write_all(&(header.len() as u16).to_le_bytes())?;
    w.write_all(header.as_bytes())?;
    const CHUNK: usize = 1 << 16;
    match field.samples() {
        Samples::U8(v) => w.write_all(v)?,
        Samples::U16(v) => {
            for c in v.chunks(CHUNK) {
                let b: Vec<u8> = c.iter().flat_map(|x| x.to_le_bytes()).collect();
                w.write_all(&b)?;
            }
        }
        Samples::F32(v) => {
            for c in v.chunks(CHUNK) {
                let b: Vec<u8> = c.iter().flat_map(|x| x.to_le_bytes()).collect();
                w.write_all(&b)?;
            }
        }
    }
    Ok(())
}

/// Saves `field` to `path` as `.npy` (through a temporary file and a
/// rename), plus the geometry sidecar when the geometry is not the default.
/// Fails with [`Error::Exists`] if `path` exists and `force` is false,
/// and replaces only a regular file ([`super::check_output`]).
pub fn save(field: &LightField, path: &Path, force: bool) -> Result<()> {
    super::check_output(path, force)?;
    super::output::remove_stale_temps(path);
    let (tmp, f) = super::output::Temp::file(path)?;
    let mut w = std::io::BufWriter::new(f);
    write(field, &mut w).map_err(|e| match e {
        Error::Io { source, .. } => Error::io(tmp.path(), source),
        e => e,
    })?;
    w.flush().map_err(|e| Error::io(tmp.path(), e))?;
    drop(w);
    tmp.commit(path)?;
    let side = geometry_sidecar(path);
    if field.geometry != Geometry::default_for(field.dims()) {
        let json =
            serde_json::to_string(&field.geometry).map_err(|e| Error::param(e.to_string()))?;
        std::fs::write(&side, json).map_err(|e| Error::io(&side, e))?;
    } else if side.exists() {
        // A stale sidecar from an earlier save would give this field a wrong geometry.
        std::fs::remove_file(&side).map_err(|e| Error::io(&side, e))?;
    }
    Ok(())
}

/// `(N1..N4, C)` of a shape: 4 axes (C = 1) or 5 axes with C in 1..=4.
fn dims_of_shape(shape: &[u64]) -> Result<([usize; 4], usize)> {
    let to_usize = |v: u64| -> Result<usize> {
        usize::try_from(v).map_err(|_| Error::format(0, format!("axis length {v} too large")))
    };
    match shape.len() {
        4 | 5 => {
            let mut dims = [0usize; 4];
            for k in 0..4 {
                dims[k] = to_usize(shape[k])?;
            }
            let c = if shape.len() == 5 { to_usize(shape[4])? } else { 1 };
            if !(1..=4).contains(&c) {
                return Err(Error::format(
                    0,
                    format!("shape {shape:?}: last axis (channels) must be 1..=4"),
                ));
            }
            Ok((dims, c))
        }
        n => Err(Error::format(
            0,
            format!("shape {shape:?} has {n} axes; a light field needs (N1, N2, N3, N4) or (N1, N2, N3, N4, C)"),
        )),
    }
}

fn parse_header(bytes: &[u8]) -> Result<Header> {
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
    need(8)?;
    if !is_npy(bytes) {
        return Err(Error::format(
            0,
            "not a .npy file (magic \\x93NUMPY missing)",
        ));
    }
    let major = bytes[6];
    let (hlen, start) = match major {
        1 => {
            need(10)?;
            (u16::from_le_bytes([bytes[8], bytes[9]]) as usize, 10)
        }
        2 | 3 => {
            need(12)?;
            let l = u32::from_le_bytes([bytes[8], bytes[9], bytes[10], bytes[11]]);
            (usize::try_from(l).unwrap_or(usize::MAX), 12)
        }
        v => return Err(Error::format(6, format!("unsupported .npy version {v}"))),
    };
    if hlen > MAX_HEADER {
        return Err(Error::Limit {
            what: ".npy header length",
            value: hlen as u64,
            limit: MAX_HEADER as u64,
        });
    }
    need(start + hlen)?;
    let text = std::str::from_utf8(&bytes[start..start + hlen])
        .map_err(|_| Error::format(start as u64, ".npy header is not text"))?;
    let dict = parse_dict(text).map_err(|what| Error::format(start as u64, what))?;
    let mut descr = None;
    let mut fortran = None;
    let mut shape = None;
    for (k, v) in dict {
        match (k.as_str(), v) {
            ("descr", Value::Str(s)) => descr = Some(s),
            ("fortran_order", Value::Bool(b)) => fortran = Some(b),
            ("shape", Value::Tuple(t)) => shape = Some(t),
            (k, _) => {
                return Err(Error::format(
                    start as u64,
                    format!("unexpected .npy header entry '{k}'"),
                ))
            }
        }
    }
    let (Some(descr), Some(fortran), Some(shape)) = (descr, fortran, shape) else {
        return Err(Error::format(
            start as u64,
            ".npy header lacks descr, fortran_order or shape",
        ));
    };
    if fortran {
        return Err(Error::format(
            start as u64,
            "fortran_order arrays are not supported; save np.ascontiguousarray(a)",
        ));
    }
    let dtype = match descr.as_str() {
        "|u1" | "<u1" | "=u1" | "u1" | "|B" | "B" => Dtype::U1,
        "<u2" => Dtype::U2,
        "<f4" => Dtype::F4,
        d if d.starts_with('>') => {
            return Err(Error::format(
                start as u64,
                format!(
                    "big-endian dtype '{d}' is not supported; save a.astype('<{}')",
                    &d[1..]
                ),
            ))
        }
        d => {
            return Err(Error::format(
                start as u64,
                format!(
                    "dtype '{d}' is not supported (use uint8, little-endian uint16 or float32)"
                ),
            ))
        }
    };
    Ok(Header {
        dtype,
        shape,
        data_offset: start + hlen,
    })
}

/// A value in the header dict literal.
#[derive(Debug)]
enum Value {
    Str(String),
    Bool(bool),
    Tuple(Vec<u64>),
}

/// Parses the Python dict literal of a `.npy` header, e.g.
/// `{'descr': '<u2', 'fortran_order': False, 'shape': (9, 9, 512, 512, 3), }`.
fn parse_dict(text: &str) -> std::result::Result<Vec<(String, Value)>, String> {
    let mut p = Parser {
        s: text.as_bytes(),
        i: 0,
    };
    p.ws();
    p.expect(b'{')?;
    let mut out = Vec::new();
    loop {
        p.ws();
        if p.eat(b'}') {
            break;
        }
        let key = p.string()?;
        p.ws();
        p.expect(b':')?;
        p.ws();
        let value = match p.peek() {
            Some(b'\'') | Some(b'"') => Value::Str(p.string()?),
            Some(b'(') => Value::Tuple(p.tuple()?),
            Some(b'T') | Some(b'F') => Value::Bool(p.boolean()?),
            _ => return Err(format!("bad value for '{key}' in .npy header")),
        };
        out.push((key, value));
        p.ws();
        if !p.eat(b',') {
            p.ws();
            p.expect(b'}')?;
            break;
        }
    }
    p.ws();
    if p.i != p.s.len() {
        return Err("trailing characters after the .npy header dict".into());
    }
    Ok(out)
}

struct Parser<'a> {
    s: &'a [u8],
    i: usize,
}

impl Parser<'_> {
    fn peek(&self) -> Option<u8> {
        self.s.get(self.i).copied()
    }
    fn ws(&mut self) {
        while matches!(self.peek(), Some(b' ' | b'\t' | b'\n' | b'\r')) {
            self.i += 1;
        }
    }
    fn eat(&mut self, c: u8) -> bool {
        if self.peek() == Some(c) {
            self.i += 1;
            true
        } else {
            false
        }
    }
    fn expect(&mut self, c: u8) -> std::result::Result<(), String> {
        if self.eat(c) {
            Ok(())
        } else {
            Err(format!(
                "expected '{}' at character {} of the .npy header",
                c as char, self.i
            ))
        }
    }
    fn string(&mut self) -> std::result::Result<String, String> {
        let q = match self.peek() {
            Some(q @ (b'\'' | b'"')) => q,
            _ => return Err(format!("expected a string at character {}", self.i)),
        };
        self.i += 1;
        let start = self.i;
        while let Some(c) = self.peek() {
            if c == q {
                let s = String::from_utf8_lossy(&self.s[start..self.i]).into_owned();
                self.i += 1;
                return Ok(s);
            }
            self.i += 1;
        }
        Err("unterminated string in .npy header".into())
    }
    fn boolean(&mut self) -> std::result::Result<bool, String> {
        let rest = &self.s[self.i..];
        if rest.starts_with(b"True") {
            self.i += 4;
            Ok(true)
        } else if rest.starts_with(b"False") {
            self.i += 5;
            Ok(false)
        } else {
            Err(format!("expected True or False at character {}", self.i))
        }
    }
    fn tuple(&mut self) -> std::result::Result<Vec<u64>, String> {
        self.expect(b'(')?;
        let mut v = Vec::new();
        loop {
            self.ws();
            if self.eat(b')') {
                return Ok(v);
            }
            let start = self.i;
            while matches!(self.peek(), Some(b'0'..=b'9')) {
                self.i += 1;
            }
            if start == self.i {
                return Err(format!("expected an axis length at character {}", self.i));
            }
            let digits = std::str::from_utf8(&self.s[start..self.i]).map_err(|e| e.to_string())?;
            // A trailing 'L' is what Python 2 wrote for long integers.
            self.eat(b'L');
            v.push(
                digits
                    .parse::<u64>()
                    .map_err(|_| format!("axis length {digits} too large"))?,
            );
            if v.len() > 8 {
                return Err("more than 8 axes in .npy shape".into());
            }
            self.ws();
            if !self.eat(b',') {
                self.ws();
                self.expect(b')')?;
                return Ok(v);
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn file(header: &str, data: &[u8]) -> Vec<u8> {
        let mut v = MAGIC.to_vec();
        v.extend_from_slice(&[1, 0]);
        v.extend_from_slice(&(header.len() as u16).to_le_bytes());
        v.extend_from_slice(header.as_bytes());
        v.extend_from_slice(data);
        v
    }

    #[test]
    fn parses_a_hand_written_header() {
        // Python 2 style: double quotes, 'L' suffixes, no trailing comma.
        let f = file(
            "{\"descr\": \"<u2\", \"fortran_order\": False, \"shape\": (1L, 1L, 1L, 2L)}\n",
            &[1, 0, 0, 1],
        );
        let lf = parse(&f).unwrap();
        assert_eq!(lf.dims(), [1, 1, 1, 2]);
        assert_eq!(lf.channels(), 1);
        assert_eq!(lf.samples(), &Samples::U16(vec![1, 256]));
    }

    #[test]
    fn header_is_64_byte_aligned_and_readable_back() {
        let lf = LightField::new([1, 2, 1, 1], 3, Samples::U8(vec![1, 2, 3, 4, 5, 6])).unwrap();
        let mut v = Vec::new();
        write(&lf, &mut v).unwrap();
        let hlen = u16::from_le_bytes([v[8], v[9]]) as usize;
        assert_eq!((10 + hlen) % 64, 0);
        assert_eq!(v[10 + hlen - 1], b'\n');
        assert_eq!(&v[10 + hlen..], &[1, 2, 3, 4, 5, 6]);
        assert_eq!(parse(&v).unwrap(), lf);
    }

    #[test]
    fn rejects_what_it_cannot_read() {
        let ok = "{'descr': '|u1', 'fortran_order': False, 'shape': (1, 1, 1, 2), }";
        assert!(parse(&file(ok, &[1, 2])).is_ok());
        let cases = [
            (
                "{'descr': '>u2', 'fortran_order': False, 'shape': (1, 1, 1, 1), }",
                "big-endian",
            ),
            (
                "{'descr': '|u1', 'fortran_order': True, 'shape': (1, 1, 1, 1), }",
                "fortran",
            ),
            (
                "{'descr': '<i4', 'fortran_order': False, 'shape': (1, 1, 1, 1), }",
                "not supported",
            ),
            (
                "{'descr': '|u1', 'fortran_order': False, 'shape': (1, 1, 1), }",
                "axes",
            ),
            (
                "{'descr': '|u1', 'fortran_order': False, 'shape': (1, 1, 1, 1, 5), }",
                "channels",
            ),
            (
                "{'descr': '|u1', 'fortran_order': False, 'shape': (1, 0, 1, 1), }",
                "zero",
            ),
            ("{'descr': '|u1', 'shape': (1, 1, 1, 1), }", "lacks"),
            (
                "{'descr': '|u1', 'fortran_order': False, 'shape': (1, 1, 1, 1",
                "expected",
            ),
        ];
        for (h, what) in cases {
            let e = parse(&file(h, &[0])).unwrap_err().to_string();
            assert!(e.contains(what), "{h}: {e}");
        }
        // Absurd shape: refused before allocating.
        let huge =
            "{'descr': '|u1', 'fortran_order': False, 'shape': (99999999, 99999999, 9, 9), }";
        assert!(matches!(parse(&file(huge, &[])), Err(Error::Limit { .. })));
        // Every truncation of a valid file is an error.
        let full = file(ok, &[1, 2]);
        for n in 0..full.len() {
            assert!(parse(&full[..n]).is_err(), "prefix of {n} bytes accepted");
        }
        // Trailing garbage too.
        let mut long = full.clone();
        long.push(0);
        assert!(parse(&long).is_err());
    }
}
