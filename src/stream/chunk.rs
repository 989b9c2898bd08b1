//! Chunk headers and node-record payloads (lfw §4, §5).

use crate::error::{Error, Result};
use crate::stream::Limits;
use byteorder::{ByteOrder, LittleEndian as LE};

/// The 4 bytes that open every chunk (lfw §4.1).
pub const CHUNK_MAGIC: [u8; 4] = *b"LFWC";
/// Length of a chunk header in bytes (lfw §4.1).
pub const CHUNK_HEADER_LEN: usize = 44;
/// Most bytes of one varint (a zigzag-coded `i32`).
const MAX_VARINT: usize = 5;

/// The fixed fields of a chunk header (lfw §4.1).
#[derive(Clone, Copy, Debug, PartialEq, Eq, serde::Serialize)]
pub struct ChunkHeader {
    /// Level of every node in the chunk.
    pub level: usize,
    /// Stream index of the chunk's first node.
    pub first_node: u64,
    /// Nodes in the chunk (>= 1).
    pub nodes: u64,
    /// Children of all nodes before `first_node`; the first child of the
    /// chunk's first node is node `1 + children_before`.
    pub children_before: u64,
    /// Compressed payload bytes following the header.
    pub payload_len: u64,
    /// Decompressed payload bytes.
    pub raw_len: u64,
    /// CRC-32 of the compressed payload.
    pub payload_crc: u32,
    /// Quality layer of the chunk's nodes (byte 5; 0 in single-layer
    /// streams, lfw §4.4).
    pub layer: usize,
}

impl ChunkHeader {
    /// Serialises the header, with its own CRC in the last 4 bytes.
    pub fn to_bytes(&self) -> [u8; CHUNK_HEADER_LEN] {
        let mut b = [0u8; CHUNK_HEADER_LEN];
        b[0..4].copy_from_slice(&CHUNK_MAGIC);
        b[4] = self.level as u8;
        b[5] = self.layer as u8;
        LE::write_u64(&mut b[8..16], self.first_node);
        LE::write_u32(&mut b[16..20], self.nodes as u32);
        LE::write_u64(&mut b[20..28], self.children_before);
        LE::write_u32(&mut b[28..32], self.payload_len as u32);
        LE::write_u32(&mut b[32..36], self.raw_len as u32);
        LE::write_u32(&mut b[36..40], self.payload_crc);
        let crc = crc32fast::hash(&b[..40]);
        LE::write_u32(&mut b[40..44], crc);
        b
    }

    /// Parses a chunk header from exactly [`CHUNK_HEADER_LEN`] bytes.
    /// `None` when the magic or the header CRC does not match.
    pub fn parse(b: &[u8]) -> Option<ChunkHeader> {
        if b.len() < CHUNK_HEADER_LEN || b[0..4] != CHUNK_MAGIC {
            return None;
        }
        if crc32fast::hash(&b[..40]) != LE::read_u32(&b[40..44]) {
            return None;
        }
        Some(ChunkHeader {
            level: b[4] as usize,
            first_node: LE::read_u64(&b[8..16]),
            nodes: LE::read_u32(&b[16..20]) as u64,
            children_before: LE::read_u64(&b[20..28]),
            payload_len: LE::read_u32(&b[28..32]) as u64,
            raw_len: LE::read_u32(&b[32..36]) as u64,
            payload_crc: LE::read_u32(&b[36..40]),
            layer: b[5] as usize,
        })
    }

    /// Checks the sizes against the limits and against what `nodes` records
    /// of `channels` channels can occupy (lfw §4.2), before any allocation.
    pub fn check(&self, channels: usize, limits: &Limits, offset: u64) -> Result<()> {
        for (what, v) in [
            ("chunk payload bytes", self.payload_len),
            ("chunk raw bytes", self.raw_len),
        ] {
            if v > limits.max_chunk_bytes {
                return Err(Error::Limit {
                    what,
                    value: v,
                    limit: limits.max_chunk_bytes,
                });
            }
        }
        if self.nodes == 0 || self.nodes > limits.max_nodes {
            return Err(Error::format(
                offset + 16,
                format!("bad chunk node count {}", self.nodes),
            ));
        }
        let mask = if self.level >= 2 { 2 } else { 0 };
        let min = self.nodes * (mask + 2 * channels as u64);
        let max = self.nodes * (mask + channels as u64 * (2 + 16 * MAX_VARINT as u64));
        if self.raw_len < min || self.raw_len > max {
            return Err(Error::format(
                offset + 32,
                format!(
                    "chunk raw length {} impossible for {} nodes",
                    self.raw_len, self.nodes
                ),
            ));
        }
        Ok(())
    }
}

/// The decoded records of one chunk (lfw §5.2), in node order.
#[derive(Clone, Debug, Default, PartialEq, Eq)]
pub struct ChunkNodes {
    /// Child mask per node (all 0 at levels 1 and 0).
    pub masks: Vec<u16>,
    /// Significance mask per node and channel (`nodes * channels`).
    pub sig: Vec<u16>,
    /// Quantised values, node by node, channel by channel, subband by subband.
    pub vals: Vec<i32>,
}

/// Builds the raw (uncompressed) payload of a chunk: masks, then
/// significance masks, then zigzag varint values (lfw §5.2).
pub fn encode_raw(level: usize, nodes: &ChunkNodes, out: &mut Vec<u8>) {
    if level >= 2 {
        for m in &nodes.masks {
            out.extend_from_slice(&m.to_le_bytes());
        }
    }
    for s in &nodes.sig {
        out.extend_from_slice(&s.to_le_bytes());
    }
    for &v in &nodes.vals {
        let mut z = ((v << 1) ^ (v >> 31)) as u32;
        while z >= 0x80 {
            out.push((z as u8) | 0x80);
            z >>= 7;
        }
        out.push(z as u8);
    }
}

/// Length in bytes of the raw records [`encode_raw`] builds (lfw §4.2).
pub fn raw_len(level: usize, nodes: &ChunkNodes) -> u64 {
    let masks = if level >= 2 { 2 * nodes.masks.len() } else { 0 };
    let vals: usize = nodes
        .vals
        .iter()
        .map(|&v| {
            let z = ((v << 1) ^ (v >> 31)) as u32;
            (32 - z.leading_zeros() as usize).div_ceil(7).max(1)
        })
        .sum();
    (masks + 2 * nodes.sig.len() + vals) as u64
}

/// Parses a raw payload of `count` nodes. `split` is the mask of the axes
/// the level splits (child slots and subbands must lie inside it); `root`
/// allows the DC bit (subband 0). Every inconsistency is a format error at
/// `offset` (the chunk's byte offset).
pub fn decode_raw(
    raw: &[u8],
    level: usize,
    count: usize,
    channels: usize,
    split: u8,
    root: bool,
    offset: u64,
) -> Result<ChunkNodes> {
    let bad = |what: &str| Error::format(offset, format!("chunk payload: {what}"));
    let mask_len = if level >= 2 { 2 * count } else { 0 };
    let sig_len = 2 * count * channels;
    if raw.len() < mask_len + sig_len {
        return Err(bad("shorter than its masks"));
    }
    let rd = |o: usize| u16::from_le_bytes([raw[o], raw[o + 1]]);
    let slots_ok: u32 = (0..16u16)
        .filter(|&c| c as u8 & !split == 0)
        .fold(0, |m, c| m | 1 << c);
    let masks: Vec<u16> = (0..count)
        .map(|i| if level >= 2 { rd(2 * i) } else { 0 })
        .collect();
    if masks.iter().any(|&m| m as u32 & !slots_ok != 0) {
        return Err(bad("child mask outside the level's split axes"));
    }
    let sig_ok = slots_ok as u16 & if root { 0xffff } else { 0xfffe };
    let sig: Vec<u16> = (0..count * channels)
        .map(|i| rd(mask_len + 2 * i))
        .collect();
    if sig.iter().any(|&s| s & !sig_ok != 0) {
        return Err(bad("significance bit outside the level's subbands"));
    }
    let n: usize = sig.iter().map(|s| s.count_ones() as usize).sum();
    let body = &raw[mask_len + sig_len..];
    if body.len() < n || body.len() > n * MAX_VARINT {
        return Err(bad(
            "value section length does not match the significance masks",
        ));
    }
    let mut vals = Vec::with_capacity(n);
    let mut p = 0usize;
    for _ in 0..n {
        let mut z: u32 = 0;
        let mut shift = 0;
        loop {
            let Some(&byte) = body.get(p) else {
                return Err(bad("value section ends inside a varint"));
            };
            p += 1;
            if shift == 28 && byte > 0x0f {
                return Err(bad("varint too long"));
            }
            z |= ((byte & 0x7f) as u32) << shift;
            if byte & 0x80 == 0 {
                break;
            }
            shift += 7;
        }
        vals.push(((z >> 1) as i32) ^ -((z & 1) as i32));
    }
    if p != body.len() {
        return Err(bad("trailing bytes after the values"));
    }
    Ok(ChunkNodes { masks, sig, vals })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn raw_payload_round_trips_and_rejects_garbage() {
        let nodes = ChunkNodes {
            masks: vec![0b1000_0000_0000_0001, 0b11],
            sig: vec![0b1110, 0, 0b1000_0000_0000_0000, 0b10],
            vals: vec![-1, 1 << 29, i32::MIN + 1, 7, 0x7fff_ffff],
        };
        let mut raw = Vec::new();
        encode_raw(3, &nodes, &mut raw);
        // zigzag(-1) = 1 (1 byte), zigzag(2^29) = 2^30 (5 bytes), ...
        assert_eq!(raw[4 + 8], 1);
        let back = decode_raw(&raw, 3, 2, 2, 0xf, false, 0).unwrap();
        assert_eq!(back, nodes);
        // A mask bit outside a level that splits only axis 3 (bit 0b0001).
        assert!(decode_raw(&raw, 3, 2, 2, 0b0001, false, 0).is_err());
        // One byte short, one byte too many.
        assert!(decode_raw(&raw[..raw.len() - 1], 3, 2, 2, 0xf, false, 0).is_err());
        let mut long = raw.clone();
        long.push(0);
        assert!(decode_raw(&long, 3, 2, 2, 0xf, false, 0).is_err());
    }

    #[test]
    fn header_round_trips_and_its_crc_catches_flips() {
        let h = ChunkHeader {
            level: 4,
            first_node: 77,
            nodes: 12,
            children_before: 300,
            payload_len: 999,
            raw_len: 2000,
            payload_crc: 0xdead_beef,
            layer: 3,
        };
        let b = h.to_bytes();
        assert_eq!(ChunkHeader::parse(&b), Some(h));
        for bit in 0..(8 * CHUNK_HEADER_LEN) {
            let mut c = b;
            c[bit / 8] ^= 1 << (bit % 8);
            assert_eq!(ChunkHeader::parse(&c), None, "flip {bit}");
        }
    }
}
