//! A sans-IO incremental decoder: feed it byte slices as they arrive
//! ([`IncrementalDecoder::feed`]), query or render it at any moment.
//!
//! Like png's `StreamingDecoder`, a short input is an ordinary state, not
//! an error: until the header is complete [`IncrementalDecoder::view`] says
//! how many bytes it still needs; afterwards every complete chunk is decoded
//! as soon as its last byte arrives (lfw §4: chunks decode on their own), and
//! queries see the nodes of all chunks so far, with the missing ones
//! contributing zero (lfw §6.2). Consumed bytes are dropped: memory is the
//! decoded chunks plus at most one partial chunk. The result after the
//! whole stream, however it was split, equals that of
//! [`crate::decode::Decoder`] on the whole buffer (same query engine).
//! No files or threads inside: [`read_from`] is the `Read` adaptor.

use crate::decode::Chain;
use crate::error::{Error, Result};
use crate::field::{Geometry, LightField, RaySource};
use crate::stream::chunk::{ChunkHeader, CHUNK_HEADER_LEN};
use crate::stream::lazy::{
    check_haar, check_query, query_chunks, region_by_queries, Chunk, ChunkMap, ChunkOrder, Chunks,
};
use crate::stream::reader::ChunkInfo;
use crate::stream::{Header, Limits};
use std::cell::RefCell;
use std::io::Read;

/// Where an [`IncrementalDecoder`] stands.
#[derive(Clone, Copy, Debug, PartialEq, Eq, serde::Serialize)]
pub enum Status {
    /// The header is not complete yet: it needs at least this many bytes in all.
    NeedHeader(u64),
    /// The header is parsed; `chunks` complete chunks so far.
    Partial {
        /// Chunks decoded.
        chunks: usize,
    },
    /// Every chunk the header announces has been decoded.
    Complete,
}

/// The refusal of bytes after the last chunk (their count is unknown while
/// they stream in).
const TRAILING: &str = "bytes after the end of the stream (another stream appended, or garbage): --salvage decodes the stream and ignores them";

/// The incremental decoder (module docs).
#[derive(Debug)]
pub struct IncrementalDecoder {
    limits: Limits,
    /// Bytes received and not consumed; `pending[0]` is at stream offset `base`.
    pending: Vec<u8>,
    base: u64,
    received: u64,
    header: Option<(Header, Chain, ChunkOrder)>,
    /// The parsed header of the chunk whose payload is arriving.
    next: Option<ChunkHeader>,
    chunks: Vec<Chunk>,
    map: ChunkMap,
    failed: Option<String>,
    complete: bool,
}

impl Default for IncrementalDecoder {
    fn default() -> Self {
        Self::new(Limits::default())
    }
}

impl IncrementalDecoder {
    /// A decoder that has seen no bytes yet.
    pub fn new(limits: Limits) -> Self {
        IncrementalDecoder {
            limits,
            pending: Vec::new(),
            base: 0,
            received: 0,
            header: None,
            next: None,
            chunks: Vec::new(),
            map: ChunkMap::default(),
            failed: None,
            complete: false,
        }
    }

    /// Takes the next bytes of the stream; returns the chunks this call
    /// completed. After an error (damaged or hostile input) the decoder
    /// keeps what it had and refuses further bytes with the same message.
    pub fn feed(&mut self, bytes: &[u8]) -> Result<usize> {
        if let Some(f) = &self.failed {
            return Err(Error::format(
                self.received,
                format!("stream failed earlier: {f}"),
            ));
        }
        let before = self.chunks.len();
        let r = self.consume(bytes);
        if let Err(e) = &r {
            self.failed = Some(e.to_string());
        }
        r.map(|()| self.chunks.len() - before)
    }

    fn consume(&mut self, bytes: &[u8]) -> Result<()> {
        if self.complete && !bytes.is_empty() {
            return Err(Error::format(self.received, TRAILING));
        }
        self.received += bytes.len() as u64;
        self.pending.extend_from_slice(bytes);
        if self.header.is_none() {
            match Header::parse(&self.pending, &self.limits) {
                Ok(h) => {
                    let chain = Chain::new(&h);
                    let order = ChunkOrder::new(&h);
                    self.pending.drain(..h.len);
                    self.base = h.len as u64;
                    self.complete = h.total_chunks == 0 && h.total_nodes == 0;
                    self.header = Some((h, chain, order));
                }
                Err(Error::Truncated { .. }) => return Ok(()),
                Err(e) => return Err(e),
            }
        }
        let mut pos = 0usize;
        let r = self.decode_chunks(&mut pos);
        // Also on error: the chunks decoded before it stay counted, so
        // `bytes_used` must cover them whatever the split (issue 8).
        self.pending.drain(..pos);
        self.base += pos as u64;
        r
    }

    /// Decodes the complete chunks of `pending` from `*pos` on, advancing
    /// `*pos` past each.
    fn decode_chunks(&mut self, pos: &mut usize) -> Result<()> {
        let Some((header, _, order)) = self.header.as_mut() else {
            return Ok(());
        };
        loop {
            let rest = self.pending.len() - *pos;
            let h = match self.next {
                Some(h) => h,
                None if rest >= CHUNK_HEADER_LEN => {
                    let at = self.base + *pos as u64;
                    let h = ChunkHeader::parse(&self.pending[*pos..*pos + CHUNK_HEADER_LEN])
                        .ok_or(Error::Checksum {
                            chunk: self.chunks.len() as u64,
                            offset: at,
                        })?;
                    order.accept(&h, header, &self.limits, at)?;
                    self.next = Some(h);
                    h
                }
                None => break,
            };
            let len = CHUNK_HEADER_LEN + h.payload_len as usize;
            if rest < len {
                break;
            }
            let info = ChunkInfo {
                index: self.chunks.len() as u64,
                offset: self.base + *pos as u64,
                header: h,
            };
            let chunk = Chunk::decode_alone(&self.pending[*pos..*pos + len], header, &info)?;
            self.map.push(h.first_node, h.nodes);
            self.chunks.push(chunk);
            self.next = None;
            *pos += len;
            if order.complete(header) {
                self.complete = true;
                if *pos < self.pending.len() {
                    return Err(Error::format(self.base + *pos as u64, TRAILING));
                }
                break;
            }
        }
        Ok(())
    }

    /// Where the decoder stands.
    pub fn status(&self) -> Status {
        match &self.header {
            None => Status::NeedHeader(self.header_need()),
            Some(_) if self.complete => Status::Complete,
            Some(_) => Status::Partial {
                chunks: self.chunks.len(),
            },
        }
    }

    fn header_need(&self) -> u64 {
        match Header::parse(&self.pending, &self.limits) {
            Err(Error::Truncated { needed, .. }) => needed,
            _ => 16,
        }
    }

    /// The header, once it has arrived.
    pub fn header(&self) -> Option<&Header> {
        self.header.as_ref().map(|(h, _, _)| h)
    }

    /// Bytes fed so far.
    pub fn received(&self) -> u64 {
        self.received
    }

    /// Bytes up to the end of the last complete chunk (what queries use).
    pub fn bytes_used(&self) -> u64 {
        self.base
    }

    /// Complete chunks decoded so far.
    pub fn chunks(&self) -> usize {
        self.chunks.len()
    }

    /// True once every announced chunk has been decoded.
    pub fn is_complete(&self) -> bool {
        self.complete
    }

    /// A queryable, renderable view of what has arrived. Fails with
    /// [`Error::Truncated`] while the header is incomplete, and on a stream
    /// that is not Haar.
    pub fn view(&self) -> Result<View<'_>> {
        let Some((header, chain, _)) = &self.header else {
            return Err(Error::Truncated {
                offset: 0,
                needed: self.header_need(),
                available: self.received,
            });
        };
        check_haar(header)?;
        Ok(View {
            dec: self,
            header,
            chain,
        })
    }
}

/// [`IncrementalDecoder::view`]: queries, regions and [`RaySource`] over
/// the chunks decoded so far.
#[derive(Clone, Copy, Debug)]
pub struct View<'a> {
    dec: &'a IncrementalDecoder,
    header: &'a Header,
    chain: &'a Chain,
}

impl Chunks for IncrementalDecoder {
    fn map(&self) -> &ChunkMap {
        &self.map
    }
    #[inline]
    fn with_chunk<R>(
        &self,
        k: usize,
        _err: &RefCell<Option<Error>>,
        f: impl FnOnce(&Chunk) -> R,
    ) -> Option<R> {
        self.chunks.get(k).map(f)
    }
    #[inline]
    fn peek(&self, k: usize, f: impl FnOnce(&Chunk)) {
        if let Some(c) = self.chunks.get(k) {
            f(c);
        }
    }
}

impl View<'_> {
    /// The stream header.
    pub fn header(&self) -> &Header {
        self.header
    }

    /// The values of sample `idx`, as [`crate::decode::Decoder::query`] returns them.
    pub fn query(&self, idx: [usize; 4], out: &mut [f32]) -> Result<()> {
        check_query(self.header, idx, out)?;
        query_chunks(self.chain, self.header, self.dec, idx, out).map_or(Ok(()), Err)
    }

    /// The box `lo..hi` (half-open per axis) as a field of its own, by point queries.
    pub fn decode_region(&self, lo: [usize; 4], hi: [usize; 4]) -> Result<LightField> {
        region_by_queries(self.header, lo, hi, |i, o| {
            let _ = query_chunks(self.chain, self.header, self.dec, i, o);
        })
    }

    /// The whole field (by point queries: Haar streams).
    pub fn decode_field(&self) -> Result<LightField> {
        self.decode_region([0; 4], self.header.dims)
    }
}

impl RaySource for View<'_> {
    fn dims(&self) -> [usize; 4] {
        self.header.dims
    }
    fn channels(&self) -> usize {
        self.header.channels
    }
    fn geometry(&self) -> Geometry {
        self.header.geometry
    }
    fn sample(&self, idx: [usize; 4], out: &mut [f32]) {
        let d = self.header.dims;
        let i = [0, 1, 2, 3].map(|k| idx[k].min(d[k] - 1));
        let _ = query_chunks(self.chain, self.header, self.dec, i, out);
    }
}

/// Feeds `reader` into a new decoder in 64 KiB pieces as they arrive,
/// until end of input or `max_bytes` (then the rest is left unread: a
/// prefix render from a pipe stops reading early).
pub fn read_from(
    mut reader: impl Read,
    max_bytes: Option<u64>,
    limits: Limits,
) -> Result<IncrementalDecoder> {
    let mut dec = IncrementalDecoder::new(limits);
    let mut buf = vec![0u8; 64 << 10];
    let mut left = max_bytes.unwrap_or(u64::MAX);
    while left > 0 {
        let want = buf.len().min(usize::try_from(left).unwrap_or(usize::MAX));
        let n = match reader.read(&mut buf[..want]) {
            Ok(0) => break,
            Ok(n) => n,
            Err(e) if e.kind() == std::io::ErrorKind::Interrupted => continue,
            Err(e) => return Err(e.into()),
        };
        dec.feed(&buf[..n])?;
        left -= n as u64;
    }
    Ok(dec)
}
