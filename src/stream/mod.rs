//! The `.lfw` stream (formats/lfw.md): header, chunks, writer, reader, limits.

pub mod entropy;
