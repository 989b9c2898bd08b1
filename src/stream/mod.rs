//! The `.lfw` stream (formats/lfw.md): header, chunks, writer, reader, limits.
//!
//! A stream is a [`Header`] (lfw §3) followed by chunks (lfw §4), each
//! holding the node records (lfw §5) of a run of consecutive nodes of one
//! level in breadth-first order. [`encode`] writes a whole stream;
//! [`reader::scan`] parses the header and the chunk index of any prefix
//! without touching payloads; [`reader::decode_chunk`] decodes one chunk.
//! [`crate::decode::Decoder`] puts them together.

pub mod blocks;
pub mod chunk;
pub mod colour;
pub mod embedded;
pub mod entropy;
pub mod header;
pub mod incremental;
pub mod layers;
pub mod lazy;
pub mod mapcode;
pub mod mmap;
pub mod reader;
pub mod writer;

pub use header::{Coder, Colour, Header, Mode};

/// Stream bytes a decoder shares with its opener instead of copying them:
/// an owned buffer (`Arc::new(vec)`) or a memory map
/// ([`mmap::MappedFile`]). Version 2 decoders read their code-blocks from
/// it on first use.
pub type SharedBytes = std::sync::Arc<dyn AsRef<[u8]> + Send + Sync>;
pub use reader::{ChunkInfo, StreamIndex};
pub use writer::{encode, encode_lossless, EncodeOptions, EncodeStats, Encoded, Rate};

/// Bounds on every size and count read from a stream, checked before
/// anything is allocated (lfw §7). The default is generous; fuzzing and
/// services reading untrusted input should tighten it.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct Limits {
    /// Most samples (over all channels) the header may declare.
    pub max_samples: u64,
    /// Most nodes in a stream (node indices are 32-bit in memory).
    pub max_nodes: u64,
    /// Most bytes of one chunk payload, compressed or decompressed.
    pub max_chunk_bytes: u64,
    /// Most chunks in a stream.
    pub max_chunks: u64,
    /// Longest header accepted (later minor versions may grow it).
    pub max_header_bytes: u64,
}

impl Default for Limits {
    fn default() -> Self {
        Limits {
            max_samples: crate::field::MAX_SAMPLES,
            max_nodes: u32::MAX as u64,
            max_chunk_bytes: 1 << 30,
            max_chunks: 1 << 32,
            max_header_bytes: 1 << 16,
        }
    }
}

impl Limits {
    /// Tight limits for fuzzing and tests: 2^24 samples, 2^20 nodes, 16 MiB chunks.
    pub fn tight() -> Self {
        Limits {
            max_samples: 1 << 24,
            max_nodes: 1 << 20,
            max_chunk_bytes: 1 << 24,
            max_chunks: 1 << 20,
            max_header_bytes: 4096,
        }
    }
}
