//! # sonoservo-igtl
//!
//! OpenIGTLink messages, the protocol through which scanners (PLUS),
//! trackers, robots and 3D Slicer reach research code. It owns the wire
//! format only, and knows nothing of the servo:
//! - [`Header`]: the 58-byte big-endian header (version, type and device
//!   name, timestamp, body size, CRC-64 ECMA-182 of the body), and
//!   version 2's extended header and metadata ([`Extended`]);
//! - the bodies of IMAGE ([`Image`]: scalar type, size, the IJK-to-world
//!   matrix, sub-volume, pixels borrowed from the body), TRANSFORM
//!   ([`Transform`]), STATUS ([`Status`]), STRING ([`Text`]) and NDARRAY
//!   ([`NdArray`]);
//! - [`decode`]: a message from its header and body, refusing (with an
//!   [`IgtlError`], without allocating) a body over
//!   [`DecodeOptions::max_body`], a bad CRC, an unknown version, or a body
//!   of the wrong length for its type; [`encode`] writes a message into a
//!   buffer the caller keeps (no allocation once it is large enough).
//!
//! Checked against an implementation written by others: messages that
//! pyigtl 0.3.4 made are decoded, and the same messages encoded here are
//! byte for byte pyigtl's (`tests/pyigtl.rs`, data from
//! `tools/igtl/make_golden.py`).
//!
//! ```
//! use sonoservo_igtl::{Content, DecodeOptions, Header, Transform, decode, encode};
//! let t = Transform { matrix: [1.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 1.0, 10.0, 20.0, 30.0] };
//! let mut wire = Vec::new();
//! encode(&mut wire, 1, "ProbeToBase", 0, &Content::Transform(t))?;
//! let header = Header::parse(&wire[..58], &DecodeOptions::default())?;
//! let message = decode(&header, &wire[58..])?;
//! assert_eq!(message.content, Content::Transform(t));
//! # Ok::<(), sonoservo_igtl::IgtlError>(())
//! ```
#![deny(missing_docs)]

mod body;
mod crc;

pub use body::{Image, NdArray, ScalarType, Status, Text, Transform};
pub use crc::{Crc64, crc64};

/// The header's size, bytes.
pub const HEADER_SIZE: usize = 58;

/// Every way a message is refused.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
#[non_exhaustive]
pub enum IgtlError {
    /// Fewer bytes than the header or the body needs.
    #[error("{what}: {got} bytes, {need} needed")]
    Short {
        /// Which part.
        what: &'static str,
        /// Bytes given.
        got: usize,
        /// Bytes needed.
        need: usize,
    },
    /// A header version other than 1 and 2.
    #[error("header version {0}: only 1 and 2 are known")]
    Version(u16),
    /// The header claims a body over the configured maximum.
    #[error("body of {size} bytes claimed, at most {max} accepted")]
    TooLarge {
        /// The claimed size.
        size: u64,
        /// The maximum.
        max: u64,
    },
    /// The body's CRC-64 is not the header's.
    #[error("CRC mismatch: header {header:#018x}, body {body:#018x}")]
    Crc {
        /// The header's.
        header: u64,
        /// The body's.
        body: u64,
    },
    /// A body whose fields do not agree with its length or each other.
    #[error("{kind} body: {reason}")]
    Malformed {
        /// The message type.
        kind: &'static str,
        /// What is wrong.
        reason: &'static str,
    },
    /// A name longer than its field (12 bytes for types, 20 for devices).
    #[error("{what} {len} bytes long, at most {max}")]
    NameTooLong {
        /// Which name.
        what: &'static str,
        /// Its length.
        len: usize,
        /// The field's size.
        max: usize,
    },
}

/// How much the decoder accepts.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct DecodeOptions {
    /// The largest body accepted, bytes (default 64 MiB: a 4096 × 4096
    /// float image fits).
    pub max_body: u64,
}

impl Default for DecodeOptions {
    fn default() -> Self {
        Self { max_body: 64 << 20 }
    }
}

/// The 58-byte header.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Header {
    /// 1 (OpenIGTLink 1 and 2) or 2 (OpenIGTLink 3, extended header).
    pub version: u16,
    /// The type name, NUL-padded.
    pub type_name: [u8; 12],
    /// The device name, NUL-padded.
    pub device_name: [u8; 20],
    /// Seconds since 1970 in the high 32 bits, the fraction of a second
    /// (in 2⁻³²) in the low 32.
    pub timestamp: u64,
    /// The body's size, bytes.
    pub body_size: u64,
    /// CRC-64 ECMA-182 of the body.
    pub crc: u64,
}

fn be_u16(b: &[u8], at: usize) -> u16 {
    u16::from_be_bytes([b[at], b[at + 1]])
}

fn be_u32(b: &[u8], at: usize) -> u32 {
    u32::from_be_bytes([b[at], b[at + 1], b[at + 2], b[at + 3]])
}

fn be_u64(b: &[u8], at: usize) -> u64 {
    let mut x = [0u8; 8];
    x.copy_from_slice(&b[at..at + 8]);
    u64::from_be_bytes(x)
}

fn name(field: &[u8]) -> &str {
    let end = field.iter().position(|&c| c == 0).unwrap_or(field.len());
    std::str::from_utf8(&field[..end]).unwrap_or("")
}

impl Header {
    /// The header in the first 58 bytes of `bytes`, checked: its version,
    /// and its body size against `opts`.
    pub fn parse(bytes: &[u8], opts: &DecodeOptions) -> Result<Self, IgtlError> {
        if bytes.len() < HEADER_SIZE {
            return Err(IgtlError::Short {
                what: "header",
                got: bytes.len(),
                need: HEADER_SIZE,
            });
        }
        let mut type_name = [0u8; 12];
        type_name.copy_from_slice(&bytes[2..14]);
        let mut device_name = [0u8; 20];
        device_name.copy_from_slice(&bytes[14..34]);
        let h = Self {
            version: be_u16(bytes, 0),
            type_name,
            device_name,
            timestamp: be_u64(bytes, 34),
            body_size: be_u64(bytes, 42),
            crc: be_u64(bytes, 50),
        };
        if !(1..=2).contains(&h.version) {
            return Err(IgtlError::Version(h.version));
        }
        if h.body_size > opts.max_body {
            return Err(IgtlError::TooLarge {
                size: h.body_size,
                max: opts.max_body,
            });
        }
        Ok(h)
    }

    /// The type name without its padding.
    pub fn type_str(&self) -> &str {
        name(&self.type_name)
    }

    /// The device name without its padding.
    pub fn device_str(&self) -> &str {
        name(&self.device_name)
    }
}

/// Version 2's extended header: its own size, the metadata's, and the
/// message id.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Extended {
    /// Size of the extended header, bytes (12).
    pub size: u16,
    /// Size of the metadata header (the count and the index), bytes.
    pub metadata_header_size: u16,
    /// Size of the metadata keys and values, bytes.
    pub metadata_size: u32,
    /// The message id.
    pub message_id: u32,
}

/// A message's content.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Content<'a> {
    /// TRANSFORM.
    Transform(Transform),
    /// IMAGE.
    Image(Image<'a>),
    /// STATUS.
    Status(Status<'a>),
    /// STRING.
    Text(Text<'a>),
    /// NDARRAY.
    NdArray(NdArray<'a>),
    /// Any other type: its content bytes.
    Other(&'a [u8]),
}

impl Content<'_> {
    /// The type name on the wire.
    pub fn type_name(&self) -> &'static str {
        match self {
            Content::Transform(_) => "TRANSFORM",
            Content::Image(_) => "IMAGE",
            Content::Status(_) => "STATUS",
            Content::Text(_) => "STRING",
            Content::NdArray(_) => "NDARRAY",
            Content::Other(_) => "",
        }
    }
}

/// A decoded message, borrowing its body.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Message<'a> {
    /// The header.
    pub header: Header,
    /// Version 2's extended header.
    pub extended: Option<Extended>,
    /// Version 2's metadata: `(key, encoding, value)` in [`Message::metadata`].
    metadata: &'a [u8],
    /// The content.
    pub content: Content<'a>,
}

impl<'a> Message<'a> {
    /// Version 2's metadata, `(key, value encoding, value bytes)` each; an
    /// empty iterator for version 1 or a malformed index.
    pub fn metadata(&self) -> impl Iterator<Item = (&'a str, u16, &'a [u8])> + 'a {
        let m = self.metadata;
        let count = if m.len() >= 2 {
            be_u16(m, 0) as usize
        } else {
            0
        };
        let index_end = 2 + 8 * count;
        let valid = m.len() >= index_end;
        let mut at = index_end;
        (0..if valid { count } else { 0 }).map_while(move |i| {
            let e = 2 + 8 * i;
            let (key_len, encoding, value_len) = (
                be_u16(m, e) as usize,
                be_u16(m, e + 2),
                be_u32(m, e + 4) as usize,
            );
            let key = m.get(at..at + key_len)?;
            let value = m.get(at + key_len..at + key_len + value_len)?;
            at += key_len + value_len;
            Some((std::str::from_utf8(key).ok()?, encoding, value))
        })
    }
}

/// The message of `header` from its `body` (the `body_size` bytes after
/// the header): the CRC checked, the content parsed by type.
pub fn decode<'a>(header: &Header, body: &'a [u8]) -> Result<Message<'a>, IgtlError> {
    decode_with_crc(header, body, crc64(body))
}

/// As [`decode`], with the body's CRC-64 already computed (by [`Crc64`],
/// piece by piece as the body arrived): a reader checks a large image
/// without a second pass over it.
pub fn decode_with_crc<'a>(
    header: &Header,
    body: &'a [u8],
    crc: u64,
) -> Result<Message<'a>, IgtlError> {
    if (body.len() as u64) != header.body_size {
        return Err(IgtlError::Short {
            what: "body",
            got: body.len(),
            need: header.body_size.min(usize::MAX as u64) as usize,
        });
    }
    if crc != header.crc {
        return Err(IgtlError::Crc {
            header: header.crc,
            body: crc,
        });
    }
    let (extended, content, metadata) = if header.version == 2 {
        let bad = |reason| IgtlError::Malformed {
            kind: "extended header",
            reason,
        };
        if body.len() < 12 {
            return Err(bad("shorter than 12 bytes"));
        }
        let x = Extended {
            size: be_u16(body, 0),
            metadata_header_size: be_u16(body, 2),
            metadata_size: be_u32(body, 4),
            message_id: be_u32(body, 8),
        };
        let meta = x.metadata_header_size as usize + x.metadata_size as usize;
        let start = x.size as usize;
        if start < 12 || start + meta > body.len() {
            return Err(bad("sizes beyond the body"));
        }
        let end = body.len() - meta;
        (Some(x), &body[start..end], &body[end..])
    } else {
        (None, body, &body[..0])
    };
    let content = match header.type_str() {
        "TRANSFORM" => Content::Transform(Transform::parse(content)?),
        "IMAGE" => Content::Image(Image::parse(content)?),
        "STATUS" => Content::Status(Status::parse(content)?),
        "STRING" => Content::Text(Text::parse(content)?),
        "NDARRAY" => Content::NdArray(NdArray::parse(content)?),
        _ => Content::Other(content),
    };
    Ok(Message {
        header: *header,
        extended,
        metadata,
        content,
    })
}

/// Appends the whole message (header and body) for `content` to `out`,
/// cleared first: header `version` 1 or 2 (2 with an extended header,
/// message id 0 and no metadata), `device` (at most 20 bytes) and the
/// `timestamp`. No allocation once `out` holds the message's size.
pub fn encode(
    out: &mut Vec<u8>,
    version: u16,
    device: &str,
    timestamp: u64,
    content: &Content<'_>,
) -> Result<(), IgtlError> {
    if !(1..=2).contains(&version) {
        return Err(IgtlError::Version(version));
    }
    if device.len() > 20 {
        return Err(IgtlError::NameTooLong {
            what: "device name",
            len: device.len(),
            max: 20,
        });
    }
    if let Content::Other(_) = content {
        return Err(IgtlError::Malformed {
            kind: "other",
            reason: "a message of unknown type cannot be encoded",
        });
    }
    out.clear();
    out.resize(HEADER_SIZE, 0);
    if version == 2 {
        // Extended header: its size, no metadata (a count of 0 in a
        // 2-byte metadata header), message id 0.
        out.extend_from_slice(&12u16.to_be_bytes());
        out.extend_from_slice(&2u16.to_be_bytes());
        out.extend_from_slice(&0u32.to_be_bytes());
        out.extend_from_slice(&0u32.to_be_bytes());
    }
    body::write(content, out)?;
    if version == 2 {
        out.extend_from_slice(&0u16.to_be_bytes());
    }
    let body_size = (out.len() - HEADER_SIZE) as u64;
    let crc = crc64(&out[HEADER_SIZE..]);
    out[0..2].copy_from_slice(&version.to_be_bytes());
    out[2..2 + content.type_name().len()].copy_from_slice(content.type_name().as_bytes());
    out[14..14 + device.len()].copy_from_slice(device.as_bytes());
    out[34..42].copy_from_slice(&timestamp.to_be_bytes());
    out[42..50].copy_from_slice(&body_size.to_be_bytes());
    out[50..58].copy_from_slice(&crc.to_be_bytes());
    Ok(())
}

#[cfg(test)]
mod tests;
