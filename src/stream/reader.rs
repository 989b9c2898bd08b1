//! Reading a stream: the chunk index of any prefix (headers only), and the
//! independent decoding of one chunk (lfw §4, §6).

use crate::error::{Error, Result};
use crate::stream::chunk::{self, ChunkHeader, ChunkNodes, CHUNK_HEADER_LEN, CHUNK_MAGIC};
use crate::stream::entropy::{self, ChunkShape};
use crate::stream::{Coder, Header, Limits};

/// One chunk found in a stream.
#[derive(Clone, Copy, Debug, PartialEq, Eq, serde::Serialize)]
pub struct ChunkInfo {
    /// Ordinal of the chunk among those found.
    pub index: u64,
    /// Byte offset of the chunk header.
    pub offset: u64,
    /// The parsed chunk header.
    pub header: ChunkHeader,
}

impl ChunkInfo {
    /// Byte range of the compressed payload.
    pub fn payload_range(&self) -> std::ops::Range<usize> {
        let start = self.offset as usize + CHUNK_HEADER_LEN;
        start..start + self.header.payload_len as usize
    }

    /// Offset just past the chunk.
    pub fn end(&self) -> u64 {
        self.offset + (CHUNK_HEADER_LEN as u64) + self.header.payload_len
    }
}

/// The header and the chunk index of a stream prefix.
#[derive(Clone, Debug, PartialEq, serde::Serialize)]
pub struct StreamIndex {
    /// The stream header.
    pub header: Header,
    /// Complete chunks, in stream order.
    pub chunks: Vec<ChunkInfo>,
    /// Bytes up to the end of the last complete chunk.
    pub bytes_used: u64,
    /// True when every chunk the header announces is present.
    pub complete: bool,
    /// Offsets of damaged chunk headers skipped in salvage mode.
    pub damaged_headers: Vec<u64>,
    /// Bytes after the end of the stream: after its last chunk (the one
    /// that ends the last layer's nodes), or from a stream header's magic
    /// where a chunk header was expected (a second stream appended). A
    /// strict decoder refuses them; a salvaging one ignores and reports them.
    pub trailing: u64,
    /// True when [`StreamIndex::trailing`] starts with a stream header's magic.
    pub trailing_stream: bool,
}

impl StreamIndex {
    /// For a strict reader of a stream of `len` bytes: an error when bytes
    /// follow the end of the stream ([`StreamIndex::trailing`]).
    pub fn check_trailing(&self, len: u64) -> Result<()> {
        check_trailing(len, self.trailing, self.trailing_stream)
    }
}

/// The error of a strict reader for `trailing` bytes after the end of a
/// stream of `len` bytes (`stream`: they start with a stream header's magic).
pub(crate) fn check_trailing(len: u64, trailing: u64, stream: bool) -> Result<()> {
    if trailing == 0 {
        return Ok(());
    }
    Err(Error::format(
        len.saturating_sub(trailing),
        format!(
            "{trailing} bytes after the end of the stream ({}): --salvage decodes the stream and ignores them",
            if stream {
                "another stream appended"
            } else {
                "not part of it"
            }
        ),
    ))
}

/// Parses the header and every complete chunk header of `bytes`, without
/// reading payloads (time proportional to the number of chunks). A partial
/// last chunk ends the prefix. A chunk header whose CRC fails is an
/// [`Error::Checksum`], or, with `salvage`, skipped by searching for the
/// next valid chunk header (lfw §6.3). The search starts at the payload of
/// the chunk before, not past the bad header: a byte deleted inside that
/// payload moves the next header one byte *before* where it was expected.
/// A bad header is reported ([`StreamIndex::damaged_headers`]) only when
/// the bytes skipped could have held one (a byte inserted in a payload
/// skips less than a chunk header).
pub fn scan(bytes: &[u8], limits: &Limits, salvage: bool) -> Result<StreamIndex> {
    let header = Header::parse(bytes, limits)?;
    let levels = header.levels;
    let mut chunks: Vec<ChunkInfo> = Vec::new();
    let mut damaged = Vec::new();
    let mut off = header.len;
    let mut next_node = 0u64;
    let mut level = levels;
    let mut children = 0u64;
    let mut layer = 0usize;
    // Nodes of the layers before `layer`.
    let mut layer_nodes = 0u64;
    // Where a resync may start: the payload of the last chunk accepted.
    let mut search_from = off;
    // Where the bytes after the stream start, once that is known.
    let mut stream_end: Option<usize> = None;
    let mut magic = NextMagic::default();
    while bytes.len() - off >= CHUNK_HEADER_LEN {
        // The last chunk of the last layer ends the stream.
        let last = chunks.last().map(|c| &c.header);
        if last.is_some_and(|h| {
            h.layer + 1 == header.layers
                && layer_nodes.saturating_add(next_node) == header.total_nodes
        }) {
            stream_end = Some(off);
            break;
        }
        if bytes[off..].starts_with(&crate::stream::header::MAGIC) {
            stream_end = Some(off);
            break;
        }
        let Some(h) = ChunkHeader::parse(&bytes[off..off + CHUNK_HEADER_LEN]) else {
            if !salvage {
                return Err(Error::Checksum {
                    chunk: chunks.len() as u64,
                    offset: off as u64,
                });
            }
            // Not past the magic of a stream appended after this one (the
            // search is kept: one pass over the bytes however many headers
            // are bad).
            let next_stream = magic.next_at(bytes, off);
            let found = resync(&bytes[..next_stream.unwrap_or(bytes.len())], search_from);
            if found.is_none() && next_stream.is_some() {
                damaged.push(off as u64);
                stream_end = next_stream;
                break;
            }
            match found {
                Some(o) => {
                    if o >= off + CHUNK_HEADER_LEN {
                        damaged.push(off as u64);
                    }
                    search_from = o + 1;
                    off = o;
                    continue;
                }
                None => {
                    damaged.push(off as u64);
                    break;
                }
            }
        };
        let at = off as u64;
        h.check(header.channels, limits, at)?;
        // Quality layers (lfw §4.4): each layer is a tree of its own, with
        // its own node numbering, after the previous one.
        if h.layer != layer {
            if h.layer < layer || h.layer >= header.layers {
                return Err(Error::format(
                    at,
                    format!("chunk of layer {} out of order", h.layer),
                ));
            }
            layer = h.layer;
            layer_nodes += next_node;
            next_node = 0;
            level = levels;
            children = 0;
        }
        // Order (lfw §4.3): nodes contiguous (gaps only past damage), levels
        // from the root down, the root alone in its chunk.
        let contiguous = h.first_node == next_node;
        // Checked: in salvage mode `first_node` may be any u64 (a gap past
        // damage), so the sum can overflow; overflow is out of range.
        let end = h.first_node.checked_add(h.nodes);
        let order_ok = (contiguous || salvage && h.first_node > next_node)
            && h.level <= level
            && (h.level >= 1 || levels == 0)
            && (h.level == levels) == (h.first_node == 0)
            && (h.level != levels || h.nodes == 1)
            && h.children_before >= children
            && end.is_some_and(|e| e.saturating_add(layer_nodes) <= header.total_nodes);
        let (true, Some(end)) = (order_ok, end) else {
            return Err(Error::format(
                at,
                "chunk out of order or beyond the announced nodes",
            ));
        };
        if chunks.len() as u64 >= limits.max_chunks.min(header.total_chunks) {
            return Err(Error::format(at, "more chunks than the header announces"));
        }
        if (bytes.len() - off - CHUNK_HEADER_LEN) < h.payload_len as usize {
            break; // partial chunk: the prefix ends here
        }
        let info = ChunkInfo {
            index: chunks.len() as u64,
            offset: at,
            header: h,
        };
        search_from = off + CHUNK_HEADER_LEN;
        off = info.end() as usize;
        next_node = end;
        level = h.level;
        children = h.children_before;
        chunks.push(info);
    }
    let bytes_used = chunks.last().map_or(header.len as u64, |c| c.end());
    // A complete stream with fewer bytes after it than a chunk header.
    let at_end = chunks.last().is_some_and(|h| {
        h.header.layer + 1 == header.layers
            && layer_nodes.saturating_add(next_node) == header.total_nodes
    });
    if stream_end.is_none() && at_end && off < bytes.len() {
        stream_end = Some(off);
    }
    let trailing = stream_end.map_or(0, |e| (bytes.len() - e) as u64);
    let trailing_stream =
        stream_end.is_some_and(|e| bytes[e..].starts_with(&crate::stream::header::MAGIC));
    let complete = chunks.len() as u64 == header.total_chunks
        && layer + 1 == header.layers
        && layer_nodes + next_node == header.total_nodes;
    Ok(StreamIndex {
        header,
        chunks,
        bytes_used,
        complete,
        damaged_headers: damaged,
        trailing,
        trailing_stream,
    })
}

/// The first stream header magic at or after an offset, remembered: a
/// later question from an offset between the last one and the answer
/// gets the same answer without a search.
#[derive(Default)]
struct NextMagic {
    /// The last search: from where, and what it found.
    last: Option<(usize, Option<usize>)>,
}

impl NextMagic {
    fn next_at(&mut self, bytes: &[u8], from: usize) -> Option<usize> {
        if let Some((start, found)) = self.last {
            let before_it = match found {
                None => true,
                Some(f) => from <= f,
            };
            if start <= from && before_it {
                return found;
            }
        }
        let m = &crate::stream::header::MAGIC;
        let found = bytes
            .get(from..)
            .and_then(|b| b.windows(m.len()).position(|w| w == m))
            .map(|p| from + p);
        self.last = Some((from, found));
        found
    }
}

/// The next offset at or after `from` holding a chunk header with a valid CRC.
fn resync(bytes: &[u8], from: usize) -> Option<usize> {
    let mut o = from;
    while o + CHUNK_HEADER_LEN <= bytes.len() {
        let rel = bytes[o..].windows(4).position(|w| w == CHUNK_MAGIC)?;
        o += rel;
        if o + CHUNK_HEADER_LEN <= bytes.len()
            && ChunkHeader::parse(&bytes[o..o + CHUNK_HEADER_LEN]).is_some()
        {
            return Some(o);
        }
        o += 1;
    }
    None
}

/// Decodes the payload of one chunk on its own: CRC check
/// ([`Error::Checksum`] on mismatch), then the node records (lfw §5.2)
/// through the header's coder: bounded zstd decompression and the raw
/// records, or the range coder (lfw §4.2).
pub fn decode_chunk(bytes: &[u8], header: &Header, info: &ChunkInfo) -> Result<ChunkNodes> {
    let h = &info.header;
    let payload = bytes
        .get(info.payload_range())
        .ok_or_else(|| Error::Truncated {
            offset: info.offset,
            needed: CHUNK_HEADER_LEN as u64 + h.payload_len,
            available: (bytes.len() as u64).saturating_sub(info.offset),
        })?;
    if crc32fast::hash(payload) != h.payload_crc {
        return Err(Error::Checksum {
            chunk: info.index,
            offset: info.offset,
        });
    }
    let layout = header.layout();
    let split = layout.split_mask(h.level);
    let root = h.first_node == 0;
    if header.coder == Coder::Range {
        let shape = ChunkShape {
            level: h.level,
            channels: header.channels,
            split,
            root,
        };
        // `nodes * channels` is bounded by the chunk check (lfw §4.2).
        let nodes = entropy::decode_nodes(payload, &shape, h.nodes as usize, info.offset)?;
        if chunk::raw_len(h.level, &nodes) != h.raw_len {
            return Err(Error::format(
                info.offset,
                "chunk payload: records disagree with the raw length",
            ));
        }
        return Ok(nodes);
    }
    // Streamed, so memory follows the bytes actually produced: a frame
    // whose header claims `raw_len` bytes but holds a few costs a few
    // (zstd::bulk would reserve `raw_len` up front).
    let mut raw =
        Vec::with_capacity((h.raw_len as usize).min(payload.len().saturating_mul(8) + 4096));
    zstd::stream::read::Decoder::with_buffer(payload)
        .and_then(|d| {
            std::io::Read::read_to_end(&mut std::io::Read::take(d, h.raw_len + 1), &mut raw)
        })
        .map_err(|e| Error::format(info.offset, format!("chunk payload: zstd: {e}")))?;
    if raw.len() as u64 != h.raw_len {
        return Err(Error::format(
            info.offset,
            "chunk payload: wrong decompressed length",
        ));
    }
    chunk::decode_raw(
        &raw,
        h.level,
        h.nodes as usize,
        header.channels,
        split,
        root,
        info.offset,
    )
}
