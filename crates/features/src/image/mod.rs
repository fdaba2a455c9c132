//! Contour points from a B-mode image (section V.B of the paper), in two
//! passes per ray.
//!
//! 1. **Coarse** (the paper): rays from the previous contour's centroid,
//!    the image smoothed against speckle around each ray sample, a second
//!    Gaussian along the ray, a one-directional gradient (dark inside to
//!    bright outside), and the strongest edge per ray. Rays without a
//!    clear edge are dropped. When the previous contour is known
//!    ([`track_contour`]), each ray searches only a band around it (the
//!    paper's tracked sub-block).
//! 2. **Refinement** (ours, measured in `docs/bmode.md`): around the coarse
//!    edge, samples averaged across the ray are converted back to linear
//!    intensity (undoing the display's log compression) and a two-level
//!    step is fitted by least squares, then a blurred step by the
//!    quasi-likelihood of speckle. The strongest gradient of a
//!    log-compressed image sits on the dark side of a blurred boundary
//!    (the log steepens the dark half); the step in linear intensity does
//!    not. When tracking, the strip across each ray follows the previous
//!    contour's shape, so an oblique boundary is not smeared across it.
//! 3. **Weak edges** (ours, `weak`): a ray left without an edge is
//!    refined where the other rays (from a seed) or the previous contour
//!    (tracking) put the boundary, and takes the step found there if its
//!    contrast is at least [`ExtractOptions::weak_edge_db`]; from a seed,
//!    a point far off the others' shape is dropped first. A boundary's
//!    contrast can change along it (measured on SIMUS frames beamformed
//!    with the whole aperture: 3–4 dB on one arc, 8–11 dB on the other),
//!    and one ray's gradient does not tell a faint arc from speckle.
//!
//! A control loop keeps one [`ContourExtractor`], which makes the look-up
//! tables and working arrays once; [`extract_contour`] and
//! [`track_contour`] make them on each call.
//!
//! Files by concern: `gray` (the image and its sampling), `flatten` (a
//! gain that changes with depth, taken out before), `options`,
//! `extractor` (the entry points), `shape` (the previous contour's shape),
//! `rays` (the search and the refinement), `weak` (the second pass for
//! rays without a clear edge), `edge` (the step models and the
//! speckle likelihood), `seeds` (where to start without a click),
//! `tests`.

use crate::error::FeatureError;

mod edge;
mod extractor;
mod flatten;
mod gray;
mod options;
mod rays;
mod seeds;
mod shape;
#[cfg(test)]
mod tests;
mod tracker;
mod weak;

use self::extractor::*;
pub use self::extractor::{ContourExtractor, extract_contour, track_contour};
pub use self::flatten::flatten_depth_gain;
pub use self::gray::GrayImage;
pub use self::options::ExtractOptions;
pub use self::seeds::{best_seed, seed_candidates};
pub use self::tracker::{ContourTracker, MAX_RAYS};
use self::{edge::*, rays::*, shape::*, weak::*};
