//! One OpenIGTLink connection: whole messages read from a byte stream
//! across read time-outs, and messages written from a kept buffer.

use std::io::{ErrorKind, Read, Write};
use std::net::TcpStream;
use std::time::{Duration, Instant};

use sonoservo_igtl::{
    Content, Crc64, DecodeOptions, HEADER_SIZE, Header, IgtlError, Message, decode_with_crc, encode,
};

/// Why a connection cannot go on.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
pub enum LinkError {
    /// The peer closed the connection (or it broke).
    #[error("connection closed: {0}")]
    Closed(String),
    /// The peer sent a header that cannot be framed (unknown version, a
    /// body over the maximum): the stream cannot be resynchronised.
    #[error("unframeable message: {0}")]
    Protocol(IgtlError),
}

/// What [`Link::poll`] found.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Poll {
    /// A whole message is ready: [`Link::message`].
    Ready,
    /// The deadline came first (a partial message is kept).
    Timeout,
}

/// A connection: a header and a body assembled across reads, the body's
/// CRC computed as it arrives (so the last byte's check costs nothing),
/// and an encoding buffer. Its buffers grow to the largest message seen
/// and are then reused: no allocation per message.
#[derive(Debug)]
pub struct Link {
    stream: TcpStream,
    opts: DecodeOptions,
    header_bytes: [u8; HEADER_SIZE],
    have: usize,
    header: Option<Header>,
    body: Vec<u8>,
    body_have: usize,
    crc: Crc64,
    ready: bool,
    out: Vec<u8>,
    /// When the last byte of the last whole message was read.
    pub received_at: Option<Instant>,
}

impl Link {
    /// A link on a connected stream (Nagle's delay off: a command is
    /// small and must leave at once).
    pub fn new(stream: TcpStream, opts: DecodeOptions) -> std::io::Result<Self> {
        stream.set_nodelay(true)?;
        Ok(Self {
            stream,
            opts,
            header_bytes: [0; HEADER_SIZE],
            have: 0,
            header: None,
            body: Vec::new(),
            body_have: 0,
            crc: Crc64::new(),
            ready: false,
            out: Vec::new(),
            received_at: None,
        })
    }

    /// The stream.
    pub fn stream(&self) -> &TcpStream {
        &self.stream
    }

    /// Reads until a whole message is ready or `deadline` passes.
    pub fn poll(&mut self, deadline: Instant) -> Result<Poll, LinkError> {
        if self.ready {
            // The last message was handled: start the next one.
            self.ready = false;
            self.have = 0;
            self.header = None;
            self.body_have = 0;
            self.crc = Crc64::new();
        }
        loop {
            let now = Instant::now();
            if now >= deadline {
                return Ok(Poll::Timeout);
            }
            // At least a millisecond: a zero time-out means "none".
            let wait = (deadline - now).max(Duration::from_millis(1));
            self.stream
                .set_read_timeout(Some(wait))
                .map_err(|e| LinkError::Closed(e.to_string()))?;
            let buf = match self.header {
                None => &mut self.header_bytes[self.have..],
                Some(h) => &mut self.body[self.body_have..h.body_size as usize],
            };
            let n = match self.stream.read(buf) {
                Ok(0) if !buf.is_empty() => {
                    return Err(LinkError::Closed("end of stream".into()));
                }
                Ok(n) => n,
                Err(e) if matches!(e.kind(), ErrorKind::WouldBlock | ErrorKind::TimedOut) => {
                    return Ok(Poll::Timeout);
                }
                Err(e) if e.kind() == ErrorKind::Interrupted => continue,
                Err(e) => return Err(LinkError::Closed(e.to_string())),
            };
            match self.header {
                None => {
                    self.have += n;
                    if self.have == HEADER_SIZE {
                        let h = Header::parse(&self.header_bytes, &self.opts)
                            .map_err(LinkError::Protocol)?;
                        // Checked against the maximum above, so it fits.
                        let size = h.body_size as usize;
                        if self.body.len() < size {
                            self.body.resize(size, 0);
                        }
                        self.header = Some(h);
                    }
                }
                Some(_) => {
                    self.crc
                        .update(&self.body[self.body_have..self.body_have + n]);
                    self.body_have += n;
                }
            }
            if let Some(h) = self.header
                && self.body_have as u64 == h.body_size
            {
                self.ready = true;
                self.received_at = Some(Instant::now());
                return Ok(Poll::Ready);
            }
        }
    }

    /// The header of the ready message.
    pub fn header(&self) -> Option<&Header> {
        self.header.as_ref().filter(|_| self.ready)
    }

    /// The ready message, decoded (its CRC checked); `None` when none is
    /// ready.
    pub fn message(&self) -> Option<Result<Message<'_>, IgtlError>> {
        let h = self.header.as_ref().filter(|_| self.ready)?;
        Some(decode_with_crc(
            h,
            &self.body[..h.body_size as usize],
            self.crc.value(),
        ))
    }

    /// Swaps the ready message's body with `keep` (which becomes the body
    /// buffer): a frame kept for later without a copy. Returns the header
    /// and CRC to decode `keep` with.
    pub fn take_body(&mut self, keep: &mut Vec<u8>) -> Option<(Header, u64)> {
        let h = *self.header.as_ref().filter(|_| self.ready)?;
        std::mem::swap(&mut self.body, keep);
        if self.body.len() < keep.len() {
            self.body.resize(keep.len(), 0);
        }
        Some((h, self.crc.value()))
    }

    /// Sends one message (header `version`, `device`, `timestamp`).
    pub fn send(
        &mut self,
        version: u16,
        device: &str,
        timestamp: u64,
        content: &Content<'_>,
    ) -> Result<(), LinkError> {
        encode(&mut self.out, version, device, timestamp, content).map_err(LinkError::Protocol)?;
        self.stream
            .write_all(&self.out)
            .map_err(|e| LinkError::Closed(e.to_string()))
    }

    /// Sends bytes as they are (a test peer's garbage, half a message).
    pub fn send_raw(&mut self, bytes: &[u8]) -> Result<(), LinkError> {
        self.stream
            .write_all(bytes)
            .map_err(|e| LinkError::Closed(e.to_string()))
    }
}

/// OpenIGTLink's timestamp (seconds in the high 32 bits, the fraction in
/// 2⁻³² in the low 32) of `seconds`.
pub fn timestamp(seconds: f64) -> u64 {
    let s = seconds.max(0.0);
    let whole = s.floor();
    let frac = ((s - whole) * 4_294_967_296.0).round().min(4_294_967_295.0);
    ((whole as u64) << 32) | frac as u64
}

/// Seconds of an OpenIGTLink timestamp.
pub fn seconds(timestamp: u64) -> f64 {
    (timestamp >> 32) as f64 + (timestamp & 0xffff_ffff) as f64 / 4_294_967_296.0
}
