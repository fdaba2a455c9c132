//! What stops the twist on the wire, and the node's log lines.

use std::time::Duration;

/// Why the node zeroed the twist.
#[derive(Debug, Clone, PartialEq)]
pub enum Fault {
    /// No image (or no pose) for more than `periods` control periods.
    Stale {
        /// "image" or "pose".
        what: &'static str,
        /// The limit, periods.
        periods: f64,
    },
    /// The connection closed or broke.
    Disconnected(String),
    /// A header that cannot be framed (unknown version, a body over the
    /// maximum): the connection is closed and opened again.
    Unframeable(String),
    /// A message that decodes to nothing usable (bad CRC, malformed body,
    /// an image or a pose the node cannot use).
    BadMessage(String),
    /// A message older than the last one of its device.
    OutOfOrder {
        /// The device.
        device: String,
    },
    /// Consecutive poses further apart than the limit.
    PoseJump {
        /// Translation, m.
        translation: f64,
        /// Rotation, rad.
        rotation: f64,
    },
}

impl Fault {
    /// The STATUS code that says it (OpenIGTLink's codes).
    pub fn status_code(&self) -> u16 {
        match self {
            Fault::Stale { .. } => 7,                       // time-out
            Fault::Disconnected(_) => 13,                   // not ready
            Fault::Unframeable(_) => 17,                    // unknown version / overflow
            Fault::BadMessage(m) if m.contains("CRC") => 9, // checksum error
            Fault::BadMessage(_) => 2,                      // unknown error
            Fault::OutOfOrder { .. } => 2,
            Fault::PoseJump { .. } => 3, // panic mode
        }
    }
}

impl std::fmt::Display for Fault {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            Fault::Stale { what, periods } => {
                write!(f, "no {what} for more than {periods} periods")
            }
            Fault::Disconnected(why) => write!(f, "connection lost ({why})"),
            Fault::Unframeable(why) => write!(f, "unframeable message ({why}); reconnecting"),
            Fault::BadMessage(why) => write!(f, "bad message: {why}"),
            Fault::OutOfOrder { device } => write!(f, "{device}: message older than the last one"),
            Fault::PoseJump {
                translation,
                rotation,
            } => write!(
                f,
                "pose jumped {:.2} mm / {:.2}° in one message",
                translation * 1e3,
                rotation.to_degrees()
            ),
        }
    }
}

/// One line of the node's log.
#[derive(Debug, Clone, PartialEq)]
pub enum Event {
    /// Connected to the peer.
    Connected(String),
    /// Connecting failed; the next attempt after `wait`.
    Retrying {
        /// The peer.
        addr: String,
        /// Why it failed.
        why: String,
        /// The wait.
        wait: Duration,
    },
    /// A fault: the twist is zero from now until the stream is healthy.
    Fault(Fault),
    /// Healthy frames again: the servo resumes from rest.
    Resumed {
        /// The frame it resumes at.
        iteration: usize,
    },
    /// The run ended.
    Ended(String),
}

impl std::fmt::Display for Event {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            Event::Connected(a) => write!(f, "connected to {a}"),
            Event::Retrying { addr, why, wait } => write!(
                f,
                "cannot connect to {addr} ({why}); again in {:.1} s",
                wait.as_secs_f64()
            ),
            Event::Fault(x) => write!(f, "zero twist: {x}"),
            Event::Resumed { iteration } => write!(
                f,
                "stream healthy again: servo resumes at frame {iteration}"
            ),
            Event::Ended(why) => write!(f, "run ended: {why}"),
        }
    }
}
