//! # sonoservo-node
//!
//! The servo on a real (or simulated) scanner and robot, over OpenIGTLink
//! (`sonoservo-igtl`). It owns the network side of the loop, above the
//! servo layers:
//! - [`Link`]: one connection, whole messages assembled across read
//!   time-outs with their CRC computed as the bytes arrive, buffers reused
//!   (no allocation per message);
//! - [`Node`]: `sonoservo servo --igtl`. B-mode frames (IMAGE) and probe
//!   poses `bMs` (TRANSFORM) in; the contour tracked in each frame, the
//!   servo stepped, and the commanded pose for the next period (TRANSFORM)
//!   and the twist (NDARRAY) out. Safe on the wire: a stale, broken,
//!   out-of-order or jumping stream zeroes the twist and says why (STATUS)
//!   within one period, and the servo resumes only after healthy frames;
//!   a lost connection is retried with back-off;
//! - [`scanner`]: `sonoservo igtl-sim`, the simulator's scanner and robot
//!   as an OpenIGTLink server (lockstep or at the scenario's rate).
//!
//! The node's step uses the control and features layers only; the
//! scenario (its configuration) and the run's logs are the simulator's
//! types, so that a run over TCP is logged and reported as `sonoservo
//! run` does. Blocking std sockets on one thread per connection: a loop of
//! one frame per period needs no async runtime, and the step stays
//! deterministic.

#![deny(missing_docs)]

mod link;
mod node;
pub mod recording;
pub mod scanner;
mod wire;

pub use link::{Link, LinkError, Poll, seconds, timestamp};
pub use node::{Event, Fault, Node, NodeOptions};
pub use wire::{image_matrix, mapping_from_image, pose_from_transform, transform_from_pose};

/// Every way the node or the simulated scanner fails.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[non_exhaustive]
pub enum NodeError {
    /// The scenario or the options cannot make a servo.
    #[error("setup: {0}")]
    Setup(String),
    /// A message a peer sent means nothing here (a rotated image, a
    /// matrix that is no rotation, a type the node cannot use).
    #[error("{0}")]
    BadMessage(String),
    /// A socket failed.
    #[error("network: {0}")]
    Io(String),
}
