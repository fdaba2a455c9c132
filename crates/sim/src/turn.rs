//! The turn of the desired view about the egg's own axis, which an image
//! may not see.
//!
//! An egg with `b = c` is a body of revolution about `ox`: every turn of
//! the desired view about that axis gives the same image, so an
//! image-based task fixes the probe pose only up to that turn, and an end
//! judged against the one desired pose can be a miss in pose and a match
//! in the image. With `b ≈ c` the turn changes the image by little. This
//! module says, for a run's end, how far it is from the desired view
//! turned (at the turn that brings it closest) and how much that turn
//! moves the desired section in the image, so that a study can tell an
//! end the image barely fixes from a wrong one. The judgement itself stays the
//! pose's: [`crate::sweep::Class`] is unchanged.

use nalgebra::{Isometry3, UnitQuaternion, Vector3};
use serde::Serialize;
use sonoservo_geometry::{Egg, Section};

use crate::moments::Contour;
use crate::runner::pose_error;

/// The largest move of the section in the image (m) that a turn may make
/// and still count as unseen: half a pixel of the image scenarios' frames
/// (8 cm over 768 columns), and about what the arrival tolerance's 0.5°
/// about the paper's egg's axis moves its section (0.048 mm, the unit
/// test below).
pub const UNSEEN_SECTION_CHANGE: f64 = 5e-5;

/// Rays of the contours compared (one every 5°).
const RAYS: usize = 72;

/// A run's end against the desired view turned about the egg's axis.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct TurnedEnd {
    /// The turn about the egg's `ox` that brings the desired probe pose
    /// closest to the end, rad in [−π, π).
    pub turn: f64,
    /// The end's position error against the turned desired pose, m.
    pub translation_error: f64,
    /// Its orientation error, rad.
    pub rotation_error: f64,
    /// The largest distance between the desired section and the turned
    /// view's, both in the image (the symmetric Hausdorff distance of
    /// their contours), m; infinite where the turned plane misses the egg.
    pub section_change: f64,
}

impl TurnedEnd {
    /// Whether the end is within `arrival` (m, rad) of the turned desired
    /// pose and that turn moves the section by at most
    /// [`UNSEEN_SECTION_CHANGE`]: the image cannot tell it from the
    /// desired view.
    pub fn unseen_arrival(&self, arrival: (f64, f64)) -> bool {
        self.translation_error <= arrival.0
            && self.rotation_error <= arrival.1
            && self.section_change <= UNSEEN_SECTION_CHANGE
    }
}

/// `Rx(φ)`, a turn about the egg's axis.
fn about_axis(phi: f64) -> Isometry3<f64> {
    Isometry3::from_parts(
        Default::default(),
        UnitQuaternion::from_axis_angle(&Vector3::x_axis(), phi),
    )
}

/// The end `b_m_s` against the desired view `s_m_o_star` of `egg` at
/// `b_m_o`, turned about the egg's axis by the turn that brings it
/// closest, the errors weighed by `arrival` (m, rad) as the judgement
/// weighs them.
///
/// ```
/// use nalgebra::{Isometry3, UnitQuaternion, Vector3};
/// use sonoservo_geometry::{Egg, pose::pose_from_rpy};
/// use sonoservo_sim::turn::turned_end;
/// // A nearly round egg (b/c = 1.002), and an end 6° about its axis
/// // from the desired view: 6° off in pose, the same image.
/// let egg = Egg::new(0.02, 0.025, 0.02495, 0.006)?;
/// let b_m_o = Isometry3::translation(0.0, 0.0, 0.05);
/// let s_m_o = pose_from_rpy(&Vector3::new(-0.01, -0.04, 0.003), &Vector3::new(-0.35, 0.52, -0.7));
/// let turn = UnitQuaternion::from_axis_angle(&Vector3::x_axis(), 6f64.to_radians());
/// let end = b_m_o * Isometry3::from_parts(Default::default(), turn) * s_m_o.inverse();
/// let arrival = (5e-4, 0.5f64.to_radians());
/// let t = turned_end(&egg, &b_m_o, &s_m_o, &end, arrival);
/// assert!((t.turn.to_degrees() - 6.0).abs() < 0.01);
/// assert!(t.unseen_arrival(arrival));
/// # Ok::<(), sonoservo_geometry::GeometryError>(())
/// ```
pub fn turned_end(
    egg: &Egg,
    b_m_o: &Isometry3<f64>,
    s_m_o_star: &Isometry3<f64>,
    b_m_s: &Isometry3<f64>,
    arrival: (f64, f64),
) -> TurnedEnd {
    let o_m_s_star = s_m_o_star.inverse();
    let error = |phi: f64| pose_error(&(b_m_o * about_axis(phi) * o_m_s_star), b_m_s);
    let score = |phi: f64| {
        let (t, r) = error(phi);
        f64::max(t / arrival.0, r / arrival.1)
    };
    // Every 0.5°, then every 0.005° around the best: the score is smooth
    // in the turn, and the refinement is far below the 0.5° tolerance.
    let best = |from: f64, step: f64, n: i32| {
        (-n..=n)
            .map(|k| from + f64::from(k) * step)
            .map(|phi| (phi, score(phi)))
            .min_by(|a, b| a.1.total_cmp(&b.1))
            .map_or(from, |(phi, _)| phi)
    };
    let coarse = best(0.0, 0.5f64.to_radians(), 360);
    let phi = best(coarse, 0.005f64.to_radians(), 100);
    let phi = (phi + std::f64::consts::PI).rem_euclid(std::f64::consts::TAU) - std::f64::consts::PI;
    let (translation_error, rotation_error) = error(phi);
    TurnedEnd {
        turn: phi,
        translation_error,
        rotation_error,
        section_change: section_change(egg, s_m_o_star, phi),
    }
}

/// The symmetric Hausdorff distance (m) between the section of the
/// desired view and that of the view turned by `phi` about the egg's axis,
/// both in the image; infinite where a plane misses the egg.
pub fn section_change(egg: &Egg, s_m_o_star: &Isometry3<f64>, phi: f64) -> f64 {
    // The turned probe pose is oMs' = Rx(φ)·oMs*, so sMo' = sMo*·Rx(−φ).
    let contour = |s_m_o: &Isometry3<f64>| {
        Section::new(egg, s_m_o)
            .and_then(|s| s.contour(RAYS, None))
            .map(|c| Contour::one(c.positions()))
    };
    match (
        contour(s_m_o_star),
        contour(&(s_m_o_star * about_axis(-phi))),
    ) {
        (Ok(a), Ok(b)) => f64::max(directed(&a, &b), directed(&b, &a)),
        _ => f64::INFINITY,
    }
}

/// The largest distance from a vertex of `a` to the polygon `b`.
fn directed(a: &Contour, b: &Contour) -> f64 {
    a.points
        .iter()
        .map(|p| b.edge_distance(p))
        .fold(0.0, f64::max)
}

#[cfg(test)]
mod tests {
    use super::*;
    use sonoservo_geometry::pose::pose_from_rpy;

    fn view() -> Isometry3<f64> {
        pose_from_rpy(
            &Vector3::new(-0.010, -0.040, 0.003),
            &Vector3::new(-20f64, 30.0, -40.0).map(f64::to_radians),
        )
    }

    #[test]
    fn a_body_of_revolution_hides_the_turn_and_an_egg_does_not() {
        let s_m_o = view();
        let round = Egg::new(0.02, 0.025, 0.025, 0.006).unwrap();
        for phi in [0.1, 0.5, 2.0] {
            let c = section_change(&round, &s_m_o, phi);
            assert!(c < 1e-9, "{phi}: {c}");
        }
        // The paper's egg (b 3 cm, c 2 cm): a turn moves its section by
        // 0.095 mm a degree here, and a half turn (a symmetry of every
        // egg) not at all.
        let paper = Egg::paper();
        let half_degree = section_change(&paper, &s_m_o, 0.5f64.to_radians());
        assert!((4.5e-5..5.5e-5).contains(&half_degree), "{half_degree}");
        assert!(section_change(&paper, &s_m_o, 5f64.to_radians()) > 4e-4);
        assert!(section_change(&paper, &s_m_o, std::f64::consts::PI) < 1e-9);
    }

    #[test]
    fn an_end_at_the_turned_view_is_found_with_its_turn() {
        let egg = Egg::new(0.02, 0.025, 0.0249, 0.006).unwrap();
        let b_m_o = pose_from_rpy(
            &Vector3::new(0.01, -0.02, 0.03),
            &Vector3::new(0.1, 0.2, -0.3),
        );
        let s_m_o = view();
        let phi = 8f64.to_radians();
        let end = b_m_o * about_axis(phi) * s_m_o.inverse();
        let arrival = (5e-4, 0.5f64.to_radians());
        let (t0, r0) = pose_error(&(b_m_o * s_m_o.inverse()), &end);
        assert!(t0 > 2e-3 && r0 > 7f64.to_radians(), "{t0} {r0}");
        let turned = turned_end(&egg, &b_m_o, &s_m_o, &end, arrival);
        assert!((turned.turn - phi).abs() < 1e-4, "{turned:?}");
        assert!(turned.translation_error < 1e-5 && turned.rotation_error < 1e-4);
        // b/c = 1.004: the turn moves the section by micrometres.
        assert!(turned.section_change < UNSEEN_SECTION_CHANGE, "{turned:?}");
        assert!(turned.unseen_arrival(arrival));
        // The same end on the paper's egg is a miss the image sees.
        let seen = turned_end(&Egg::paper(), &b_m_o, &s_m_o, &end, arrival);
        assert!(seen.section_change > UNSEEN_SECTION_CHANGE);
        assert!(!seen.unseen_arrival(arrival));
        // At the desired pose itself: no turn.
        let home = turned_end(&egg, &b_m_o, &s_m_o, &(b_m_o * s_m_o.inverse()), arrival);
        assert!(
            home.turn.abs() < 1e-4 && home.section_change < 1e-9,
            "{home:?}"
        );
    }
}
