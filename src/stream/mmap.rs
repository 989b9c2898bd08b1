//! Memory-mapped `.lfw` files: the one module of lfw with `unsafe`.
//!
//! [`open`] maps a file and opens a [`LazyDecoder`] over it: the chunk index
//! is read from the chunk headers (pages of the payloads are never touched
//! until a query needs them), and the operating system pages the file in
//! and out, so resident memory is the decoder's bounded chunk cache plus
//! whatever pages the kernel chooses to keep.
//!
//! ```no_run
//! let dec = lfw::stream::mmap::open("scene.lfw".as_ref())?;
//! let mut rgb = [0f32; 4];
//! dec.query([3, 4, 100, 200], &mut rgb)?;
//! # Ok::<(), lfw::Error>(())
//! ```
//!
//! ## When mapping is unsafe
//!
//! A mapping is only as stable as the file behind it. If another process
//! truncates the file while it is mapped, touching a page past the new end
//! raises `SIGBUS` and kills the process (Rust cannot turn that into an
//! error); if another process rewrites the file in place, queries see the
//! new bytes (chunk CRCs turn most such changes into [`Error::Checksum`],
//! but a torn read can still be returned). Map only files that nobody
//! modifies while they are open (write new versions to a new name and
//! rename, as `lfw` itself does). On network file systems, removable media
//! or files others may truncate, use [`open_read`] instead: the same
//! decoder over [`SeekSource`] (plain `Read + Seek`, no mapping).

use crate::error::{Error, Result};
use crate::stream::lazy::{ByteSource, LazyDecoder, LazyOptions, SeekSource};
use std::fs::File;
use std::path::{Path, PathBuf};

/// A read-only memory map of a whole file.
#[derive(Debug)]
pub struct MappedFile {
    map: memmap2::Mmap,
    path: PathBuf,
}

impl MappedFile {
    /// Maps `path` read-only (module docs: what happens if the file changes).
    pub fn open(path: &Path) -> Result<MappedFile> {
        let file = File::open(path).map_err(|e| Error::io(path, e))?;
        let len = file.metadata().map_err(|e| Error::io(path, e))?.len();
        if len == 0 {
            return Err(Error::Truncated {
                offset: 0,
                needed: 16,
                available: 0,
            });
        }
        // SAFETY: the map is read-only and private to this struct; Rust code
        // only sees it as `&[u8]` for the struct's lifetime. The remaining
        // hazard is outside the program's control and documented above:
        // another process truncating (SIGBUS) or rewriting the file while it
        // is mapped. Callers who cannot rule that out use `open_read`.
        #[allow(unsafe_code)]
        let map = unsafe { memmap2::Mmap::map(&file) }.map_err(|e| Error::io(path, e))?;
        // Queries jump between chunks: tell the kernel not to read ahead.
        #[cfg(unix)]
        let _ = map.advise(memmap2::Advice::Random);
        Ok(MappedFile {
            map,
            path: path.to_path_buf(),
        })
    }

    /// The mapped bytes.
    pub fn bytes(&self) -> &[u8] {
        &self.map
    }

    /// The file that is mapped.
    pub fn path(&self) -> &Path {
        &self.path
    }
}

impl std::ops::Deref for MappedFile {
    type Target = [u8];
    fn deref(&self) -> &[u8] {
        &self.map
    }
}

impl AsRef<[u8]> for MappedFile {
    fn as_ref(&self) -> &[u8] {
        &self.map
    }
}

impl ByteSource for MappedFile {
    fn len(&self) -> u64 {
        self.map.len() as u64
    }
    fn read_exact_at(&self, offset: u64, buf: &mut [u8]) -> Result<()> {
        self.bytes().read_exact_at(offset, buf)
    }
    fn as_slice(&self) -> Option<&[u8]> {
        Some(&self.map)
    }
}

/// Maps `path` and opens a [`LazyDecoder`] over it with the default limits
/// and cache budget ([`crate::stream::lazy::DEFAULT_CACHE_BYTES`]).
pub fn open(path: &Path) -> Result<LazyDecoder<MappedFile>> {
    open_with(path, LazyOptions::default())
}

/// [`open`] with explicit limits and cache budget.
pub fn open_with(path: &Path, opts: LazyOptions) -> Result<LazyDecoder<MappedFile>> {
    LazyDecoder::with_options(MappedFile::open(path)?, opts)
}

/// The same decoder without a mapping: reads through `Read + Seek` on the
/// file, for storage where mapping is unsafe (module docs).
pub fn open_read(path: &Path, opts: LazyOptions) -> Result<LazyDecoder<SeekSource<File>>> {
    let file = File::open(path).map_err(|e| Error::io(path, e))?;
    LazyDecoder::with_options(SeekSource::new(file)?, opts)
}
