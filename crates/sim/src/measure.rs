//! Measurement models: what the servo "sees" at the true probe pose.

use nalgebra::{Isometry3, Point2};
use sonoservo_features::image::{ContourTracker, ExtractOptions, GrayImage};
use sonoservo_features::{
    FeatureError, Features, GradientOneOptions, features, gradient_one_fit_ordered,
};
use sonoservo_geometry::{ContourPoint, Egg, Section};

use crate::SimError;
use crate::bmode::{BMode, Frame};
use crate::rng::Rng;
use serde::{Deserialize, Serialize};

/// Noise distribution of the contour points.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Noise {
    /// Uniform in `[−k, k]` pixels per coordinate.
    Uniform,
    /// Gaussian with standard deviation `k` pixels per coordinate.
    Gaussian,
}

/// The B-mode measurement's state: the synthesiser, the frame it renders,
/// and the tracked contour.
#[derive(Debug, Clone)]
pub struct ImageTracker {
    /// The synthesiser.
    pub synth: BMode,
    /// The last frame.
    pub frame: Frame,
    /// The contour followed from frame to frame (its options:
    /// [`ContourTracker::options`]), made once so that a frame's extraction
    /// allocates and zeroes nothing.
    pub tracker: ContourTracker,
    /// Fit options.
    pub fit: GradientOneOptions,
}

impl From<FeatureError> for SimError {
    fn from(e: FeatureError) -> Self {
        SimError::Measurement(e.to_string())
    }
}

impl ImageTracker {
    /// A tracker on the frames of `synth`; an error for invalid
    /// extraction options.
    pub fn new(synth: BMode, extract: ExtractOptions) -> Result<Self, SimError> {
        let frame = synth.frame();
        let tracker = ContourTracker::new(extract).map_err(|e| SimError::Invalid(e.to_string()))?;
        Ok(Self {
            synth,
            frame,
            tracker,
            fit: GradientOneOptions::default(),
        })
    }

    /// Renders the frame at `sMo` and finds the contour in it
    /// ([`ContourTracker::find`]: tracked, or searched from `seed`, the
    /// operator's click inside the section).
    pub fn observe(
        &mut self,
        egg: &Egg,
        s_m_o: &Isometry3<f64>,
        seed: impl FnOnce() -> Result<Point2<f64>, SimError>,
    ) -> Result<&[Point2<f64>], SimError> {
        self.synth.render(egg, s_m_o, &mut self.frame)?;
        let f = &self.frame;
        let image = GrayImage::new(f.cols, f.rows, &f.data)?;
        self.tracker.find(&image, &f.mapping, seed)
    }
}

/// A frame the servo saw, with what was found in it: for the report's
/// overlays (the paper's Fig. 8).
#[derive(Debug, Clone, PartialEq)]
pub struct FrameSnapshot {
    /// The control step.
    pub iteration: usize,
    /// The frame.
    pub frame: crate::image_io::GrayFrame,
    /// Its pixel mapping.
    pub mapping: sonoservo_geometry::PixelMapping,
    /// The contour points found (image plane, m).
    pub points: Vec<Point2<f64>>,
    /// The cubic fitted to them, if the fit succeeded.
    pub cubic: Option<sonoservo_geometry::Cubic>,
}

impl ImageTracker {
    /// The last frame and what was found in it.
    pub fn snapshot(&self, iteration: usize) -> FrameSnapshot {
        let points = self.tracker.points().to_vec();
        FrameSnapshot {
            iteration,
            frame: crate::image_io::GrayFrame {
                width: self.frame.cols,
                height: self.frame.rows,
                data: self.frame.data.clone(),
            },
            mapping: self.frame.mapping,
            cubic: gradient_one_fit_ordered(&points, &self.fit)
                .ok()
                .map(|f| f.cubic),
            points,
        }
    }
}

/// The most rays of a B-mode measurement.
pub use sonoservo_features::image::MAX_RAYS;

/// A source of feature measurements.
#[derive(Debug, Clone)]
pub enum Measurement {
    /// Exact features from the geometry.
    Exact,
    /// The paper's task 3: rays from the centroid of the previous contour,
    /// points perturbed by noise (m), a Gradient-one fit.
    NoisyContour {
        /// Rays per image.
        rays: usize,
        /// Noise amplitude (uniform half-width or Gaussian σ), m.
        amplitude: f64,
        /// The distribution.
        noise: Noise,
        /// The seeded noise source.
        rng: Rng,
        /// Fit options.
        fit: GradientOneOptions,
        /// Centroid of the previous contour (the next rays' origin).
        centroid: Option<Point2<f64>>,
        /// Buffers, allocated once.
        contour: Vec<ContourPoint>,
        /// Noisy points.
        points: Vec<Point2<f64>>,
    },
    /// Contour points extracted from synthesised B-mode frames (section
    /// V.B), then a Gradient-one fit for the features.
    Image(Box<ImageTracker>),
}

impl Measurement {
    /// The noisy-contour model.
    pub fn noisy_contour(rays: usize, amplitude: f64, noise: Noise, seed: u64) -> Self {
        Measurement::NoisyContour {
            rays,
            amplitude,
            noise,
            rng: Rng::new(seed),
            fit: GradientOneOptions::default(),
            centroid: None,
            contour: vec![ContourPoint::default(); rays],
            points: vec![Point2::origin(); rays],
        }
    }

    /// The B-mode measurement: frames from `synth`, contours by `extract`.
    pub fn image(synth: BMode, extract: ExtractOptions) -> Result<Self, SimError> {
        if extract.rays > MAX_RAYS {
            return Err(SimError::Invalid(format!(
                "{} rays: at most {MAX_RAYS}",
                extract.rays
            )));
        }
        Ok(Measurement::Image(Box::new(ImageTracker::new(
            synth, extract,
        )?)))
    }

    /// The features seen at the true pose `sMo`.
    pub fn measure(&mut self, egg: &Egg, s_m_o: &Isometry3<f64>) -> Result<Features, SimError> {
        if let Measurement::Exact = self {
            let section =
                Section::new(egg, s_m_o).map_err(|e| SimError::SectionLost(e.to_string()))?;
            return features(section.cubic()).map_err(|e| SimError::Measurement(e.to_string()));
        }
        self.contour_points(egg, s_m_o)?;
        let (fit, points) = match self {
            Measurement::NoisyContour { fit, points, .. } => (*fit, &points[..]),
            Measurement::Image(t) => (t.fit, t.tracker.points()),
            Measurement::Exact => return Err(SimError::Measurement("no contour model".into())),
        };
        let f = gradient_one_fit_ordered(points, &fit)
            .map_err(|e| SimError::Measurement(e.to_string()))?;
        features(&f.cubic).map_err(|e| SimError::Measurement(e.to_string()))
    }

    /// The (noisy) contour points seen at `sMo`, image plane, m: rays from
    /// the previous contour's centroid (or, if it left the section, from
    /// the geometry's interior point, as a tracker would re-detect).
    pub fn contour_points(
        &mut self,
        egg: &Egg,
        s_m_o: &Isometry3<f64>,
    ) -> Result<&[Point2<f64>], SimError> {
        if let Measurement::Image(t) = self {
            // The operator's click: a point inside the section (the
            // simulator knows it; a clinician points at the tumour).
            return t.observe(egg, s_m_o, || {
                Section::new(egg, s_m_o)
                    .map(|s| s.interior_point())
                    .map_err(|e| SimError::SectionLost(e.to_string()))
            });
        }
        let Measurement::NoisyContour {
            amplitude,
            noise,
            rng,
            centroid,
            contour,
            points,
            ..
        } = self
        else {
            return Err(SimError::Measurement(
                "contour points need the noisy_contour measurement (noise_px may be 0)".into(),
            ));
        };
        let section = Section::new(egg, s_m_o).map_err(|e| SimError::SectionLost(e.to_string()))?;
        let origin = centroid.filter(|c| section.contains(c));
        section
            .contour_into(origin, contour)
            .map_err(|e| SimError::SectionLost(e.to_string()))?;
        for (p, c) in points.iter_mut().zip(contour.iter()) {
            let (dx, dy) = match noise {
                Noise::Uniform => (
                    rng.range(-*amplitude, *amplitude),
                    rng.range(-*amplitude, *amplitude),
                ),
                Noise::Gaussian => (rng.normal() * *amplitude, rng.normal() * *amplitude),
            };
            *p = Point2::new(c.point.x + dx, c.point.y + dy);
        }
        let n = points.len() as f64;
        let sum = points
            .iter()
            .fold(nalgebra::Vector2::zeros(), |s, p| s + p.coords);
        *centroid = Some(Point2::from(sum / n));
        Ok(points)
    }
}
