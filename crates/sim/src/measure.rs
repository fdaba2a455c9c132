//! Measurement models: what the servo "sees" at the true probe pose.

use nalgebra::{Isometry3, Point2};
use sonoservo_features::{Features, GradientOneOptions, features, gradient_one_fit_ordered};
use sonoservo_geometry::{ContourPoint, Egg, Section};

use crate::SimError;
use crate::rng::Rng;
use crate::scenario::Noise;

/// A source of feature measurements. (B-mode images will be one more kind.)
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

    /// The features seen at the true pose `sMo`.
    pub fn measure(&mut self, egg: &Egg, s_m_o: &Isometry3<f64>) -> Result<Features, SimError> {
        if let Measurement::Exact = self {
            let section =
                Section::new(egg, s_m_o).map_err(|e| SimError::SectionLost(e.to_string()))?;
            return features(section.cubic()).map_err(|e| SimError::Measurement(e.to_string()));
        }
        self.contour_points(egg, s_m_o)?;
        let Measurement::NoisyContour { fit, points, .. } = self else {
            return Err(SimError::Measurement("no contour model".into()));
        };
        let f = gradient_one_fit_ordered(points, fit)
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
