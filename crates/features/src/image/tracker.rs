//! The contour of a frame sequence: tracked from the last frame's contour,
//! searched along whole rays from a seed when there is none.

use nalgebra::Point2;
use sonoservo_geometry::PixelMapping;

use super::{ContourExtractor, ExtractOptions, GrayImage};
use crate::error::FeatureError;
use crate::fit::MIN_FIT_POINTS;

/// The most rays a [`ContourTracker`] takes (the working copy of the
/// previous contour lives on the stack).
pub const MAX_RAYS: usize = 360;

/// A contour followed from frame to frame, as a scanner's loop needs it:
/// one extractor (tables made once), the last contour kept, and no
/// allocation per frame.
#[derive(Debug, Clone)]
pub struct ContourTracker {
    extractor: ContourExtractor,
    points: Vec<Point2<f64>>,
    count: usize,
    detections: usize,
    /// The rays' origin in the last frame.
    centre: Point2<f64>,
}

impl ContourTracker {
    /// A tracker with these extraction options; an error for invalid
    /// options or more than [`MAX_RAYS`] rays.
    pub fn new(opts: ExtractOptions) -> Result<Self, FeatureError> {
        if opts.rays > MAX_RAYS {
            return Err(FeatureError::InvalidOption {
                name: "rays",
                value: opts.rays as f64,
                reason: "at most 360",
            });
        }
        Ok(Self {
            extractor: ContourExtractor::new(opts)?,
            points: vec![Point2::origin(); opts.rays],
            count: 0,
            detections: 0,
            centre: Point2::new(f64::NAN, f64::NAN),
        })
    }

    /// The extraction options.
    pub fn options(&self) -> &ExtractOptions {
        self.extractor.options()
    }

    /// The contour points of the last frame (image plane, m); empty when
    /// the last frame gave too few.
    pub fn points(&self) -> &[Point2<f64>] {
        &self.points[..self.count]
    }

    /// Frames searched along whole rays: the first, and each re-detection
    /// after the track was lost.
    pub fn detections(&self) -> usize {
        self.detections
    }

    /// The last frame's points by ray, as an estimator that keeps a
    /// history per ray needs them (`NormalEstimator`): `out[k]` is the
    /// point found on ray `k` (of [`ExtractOptions::rays`] at equal angles
    /// from the rays' origin, counter-clockwise from the image's x axis),
    /// NaN where that ray found none. Errors: `out` not one slot per ray.
    pub fn points_by_ray(&self, out: &mut [Point2<f64>]) -> Result<(), FeatureError> {
        let rays = self.options().rays;
        if out.len() != rays {
            return Err(FeatureError::InvalidOption {
                name: "points by ray (one per ray)",
                value: out.len() as f64,
                reason: "must equal the rays",
            });
        }
        out.fill(Point2::new(f64::NAN, f64::NAN));
        for p in self.points() {
            out[super::weak::ray_index(p, &self.centre, rays)] = *p;
        }
        Ok(())
    }

    /// Forgets the contour: the next frame is searched from a seed.
    pub fn forget(&mut self) {
        self.count = 0;
    }

    /// The contour in `image`: tracked from the last contour, or searched
    /// along whole rays from `seed()` (the operator's click inside the
    /// section) for the first frame and whenever tracking found fewer than
    /// [`MIN_FIT_POINTS`] edges. An error of `seed` is returned as is; too
    /// few edges is [`FeatureError::EdgesLost`], and the track is then
    /// forgotten.
    pub fn find<E: From<FeatureError>>(
        &mut self,
        image: &GrayImage<'_>,
        mapping: &PixelMapping,
        seed: impl FnOnce() -> Result<Point2<f64>, E>,
    ) -> Result<&[Point2<f64>], E> {
        let mut found = 0;
        if self.count >= 3 {
            // The extractor writes into a copy: previous and new contours
            // would share one buffer otherwise.
            let mut next = [Point2::origin(); MAX_RAYS];
            let previous = &self.points[..self.count];
            self.centre = super::rays::rays_origin(previous);
            let n = self.extractor.track(image, mapping, previous, &mut next)?;
            self.points[..n].copy_from_slice(&next[..n]);
            found = n;
        }
        if found < MIN_FIT_POINTS {
            let centre = seed()?;
            self.centre = centre;
            found = self
                .extractor
                .extract(image, mapping, &centre, &mut self.points)?;
            self.detections += 1;
        }
        self.count = found;
        if found < MIN_FIT_POINTS {
            self.count = 0;
            return Err(FeatureError::EdgesLost {
                found,
                rays: self.points.len(),
                min: MIN_FIT_POINTS,
            }
            .into());
        }
        Ok(&self.points[..found])
    }
}
