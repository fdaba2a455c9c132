//! The entry points: one extraction, tracking, and the extractor a loop keeps.

use nalgebra::Point2;
use sonoservo_geometry::PixelMapping;

use super::*;

/// The most samples along one ray ([`ExtractOptions::max_radius`] / step).
pub(super) const MAX_SAMPLES: usize = 2048;

/// Finds up to `opts.rays` contour points (image plane, m) into `points`,
/// searching each ray from `centre` (m; e.g. the previous contour's
/// centroid) out to `opts.max_radius`, then refining each point once more
/// with strips bent along the shape of the points found
/// ([`ExtractOptions::follow_contour`]). Returns how many rays found an edge;
/// the points are in ray order. Allocates nothing.
///
/// ```
/// use nalgebra::Point2;
/// use sonoservo_features::image::{ExtractOptions, GrayImage, extract_contour};
/// use sonoservo_geometry::PixelMapping;
/// // A dark disc of radius 1 cm on a bright background, 0.1 mm pixels.
/// let map = PixelMapping::new(1e-4, -1e-4, 200.0, 200.0)?;
/// let data: Vec<u8> = (0..400 * 400)
///     .map(|i| {
///         let p = map.to_metric(&Point2::new((i % 400) as f64, (i / 400) as f64));
///         if p.coords.norm() < 0.01 { 60 } else { 180 }
///     })
///     .collect();
/// let image = GrayImage::new(400, 400, &data)?;
/// let mut points = [Point2::origin(); 20];
/// let n = extract_contour(&image, &map, &Point2::origin(), &ExtractOptions::default(), &mut points)?;
/// assert_eq!(n, 20);
/// assert!(points.iter().all(|p| (p.coords.norm() - 0.01).abs() < 1e-4));
/// # Ok::<(), sonoservo_features::FeatureError>(())
/// ```
pub fn extract_contour(
    image: &GrayImage<'_>,
    mapping: &PixelMapping,
    centre: &Point2<f64>,
    opts: &ExtractOptions,
    points: &mut [Point2<f64>],
) -> Result<usize, FeatureError> {
    opts.check(points.len())?;
    let tables = Tables::new(opts);
    let mut scratch = Scratch::new();
    Rays::new(image, mapping, opts, &tables, &mut scratch).extract(centre, points)
}

/// Like [`extract_contour`], but from the previous contour (ordered
/// points, m, at least 3): the rays start at its centroid and each
/// searches only within [`ExtractOptions::track_band`] of where the ray
/// crosses the previous contour (the paper's tracked sub-block), so speckle
/// far from the boundary cannot win. Allocates nothing.
pub fn track_contour(
    image: &GrayImage<'_>,
    mapping: &PixelMapping,
    previous: &[Point2<f64>],
    opts: &ExtractOptions,
    points: &mut [Point2<f64>],
) -> Result<usize, FeatureError> {
    opts.check(points.len())?;
    let tables = Tables::new(opts);
    let mut scratch = Scratch::new();
    Rays::new(image, mapping, opts, &tables, &mut scratch).track(previous, points)
}

/// [`extract_contour`] and [`track_contour`] with their look-up tables and
/// working arrays (about 120 kB) made once, in [`ContourExtractor::new`],
/// and reused frame after frame: a control loop's extractor. The free
/// functions make and zero them on every call, which was 12 % of a
/// tracked frame's instructions. Allocates only in `new`.
///
/// ```
/// use nalgebra::Point2;
/// use sonoservo_features::image::{ContourExtractor, ExtractOptions, GrayImage};
/// use sonoservo_geometry::PixelMapping;
/// // A dark disc of radius 1 cm on a bright background, 0.1 mm pixels.
/// let map = PixelMapping::new(1e-4, -1e-4, 200.0, 200.0)?;
/// let data: Vec<u8> = (0..400 * 400)
///     .map(|i| {
///         let p = map.to_metric(&Point2::new((i % 400) as f64, (i / 400) as f64));
///         if p.coords.norm() < 0.01 { 60 } else { 180 }
///     })
///     .collect();
/// let image = GrayImage::new(400, 400, &data)?;
/// let mut extractor = ContourExtractor::new(ExtractOptions::default())?;
/// let (mut first, mut next) = ([Point2::origin(); 20], [Point2::origin(); 20]);
/// let n = extractor.extract(&image, &map, &Point2::origin(), &mut first)?;
/// // Frame after frame, from the last contour:
/// let m = extractor.track(&image, &map, &first[..n], &mut next)?;
/// assert_eq!(m, 20);
/// assert!(next.iter().all(|p| (p.coords.norm() - 0.01).abs() < 1e-4));
/// # Ok::<(), sonoservo_features::FeatureError>(())
/// ```
pub struct ContourExtractor {
    pub(super) opts: ExtractOptions,
    pub(super) work: Box<(Tables, Scratch)>,
}

impl std::fmt::Debug for ContourExtractor {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("ContourExtractor")
            .field("opts", &self.opts)
            .finish_non_exhaustive()
    }
}

impl Clone for ContourExtractor {
    fn clone(&self) -> Self {
        Self {
            opts: self.opts,
            work: Box::new((self.work.0.clone(), Scratch::new())),
        }
    }
}

impl ContourExtractor {
    /// Checks the options and makes the tables; an error for options
    /// [`extract_contour`] would refuse.
    pub fn new(opts: ExtractOptions) -> Result<Self, FeatureError> {
        opts.check(opts.rays)?;
        Ok(Self {
            opts,
            work: Box::new((Tables::new(&opts), Scratch::new())),
        })
    }

    /// The options it was made with.
    pub fn options(&self) -> &ExtractOptions {
        &self.opts
    }

    /// [`extract_contour`] with this extractor's options. Allocates nothing.
    pub fn extract(
        &mut self,
        image: &GrayImage<'_>,
        mapping: &PixelMapping,
        centre: &Point2<f64>,
        points: &mut [Point2<f64>],
    ) -> Result<usize, FeatureError> {
        self.opts.check(points.len())?;
        let (tables, scratch) = &mut *self.work;
        Rays::new(image, mapping, &self.opts, tables, scratch).extract(centre, points)
    }

    /// [`track_contour`] with this extractor's options. Allocates nothing.
    pub fn track(
        &mut self,
        image: &GrayImage<'_>,
        mapping: &PixelMapping,
        previous: &[Point2<f64>],
        points: &mut [Point2<f64>],
    ) -> Result<usize, FeatureError> {
        self.opts.check(points.len())?;
        let (tables, scratch) = &mut *self.work;
        Rays::new(image, mapping, &self.opts, tables, scratch).track(previous, points)
    }
}
