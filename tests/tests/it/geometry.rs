//! Properties of the geometry layer over random eggs and poses.

use nalgebra::{Point2, Vector6};
use proptest::prelude::*;
use sonoservo_geometry::{
    PlaneMap, Section,
    pose::{se3_exp, se3_log},
    section_coefficients,
};
use sonoservo_tests::{any_egg, any_egg_and_cutting_pose, pose};

proptest! {
    #![proptest_config(sonoservo_tests::config(512))]

    /// F evaluated from the a_ij equals the egg's implicit function on the plane.
    #[test]
    fn coefficients_equal_the_egg_function(
        e in any_egg(),
        m in pose(),
        pts in proptest::collection::vec((-0.1f64..0.1, -0.1f64..0.1), 8),
    ) {
        let f = section_coefficients(&e, &m).unwrap();
        let map = PlaneMap::new(&m).unwrap();
        for (x, y) in pts {
            let exact = e.value(&map.to_object(&Point2::new(x, y)));
            let got = f.eval(x, y);
            // Relative to the size of the terms summed (F is a sum of O(1) terms).
            let scale = exact.abs().max(1.0);
            prop_assert!((got - exact).abs() <= 1e-12 * scale, "{got} vs {exact}");
        }
    }

    /// Contour points lie on both F = 0 and the egg, with unit outward
    /// normals, and never on the cubic's unbounded branch.
    #[test]
    fn contour_is_on_the_oval((e, m) in any_egg_and_cutting_pose(), n in 9usize..64) {
        let s = Section::new(&e, &m).unwrap();
        let c = s.contour(n, None).unwrap();
        let map = s.plane_map();
        for p in &c.points {
            let o = map.to_object(&p.point);
            prop_assert!(e.value(&o).abs() < 1e-10);
            prop_assert!(s.cubic().eval(p.point.x, p.point.y).abs() < 1e-10);
            prop_assert!((p.normal.norm() - 1.0).abs() < 1e-12);
            let step = 1e-7;
            prop_assert!(!s.contains(&(p.point + p.normal * step)));
            prop_assert!(s.contains(&(p.point - p.normal * step)));
            // The bounded oval lies in the egg's box; the other branch does not.
            prop_assert!(o.x.abs() <= e.a() * (1.0 + 1e-9));
            // The ray found its first crossing: the segment before it is inside.
            for f in [0.25, 0.5, 0.75, 0.999] {
                prop_assert!(s.contains(&(c.origin + (p.point - c.origin) * f)));
            }
        }
        // The centroid of a convex oval's points is inside it.
        prop_assert!(s.contains(&c.centroid()));
        // Rays from the centroid find the same curve.
        let again = s.contour(n, Some(c.centroid())).unwrap();
        for p in &again.points {
            prop_assert!(s.cubic().eval(p.point.x, p.point.y).abs() < 1e-10);
        }
    }

    /// exp(log(M)) = M over random poses.
    #[test]
    fn se3_exp_log_round_trip(m in pose()) {
        let back = se3_exp(&se3_log(&m));
        prop_assert!((back.translation.vector - m.translation.vector).norm() < 1e-13);
        prop_assert!(back.rotation.angle_to(&m.rotation) < 1e-13);
    }

    /// log(exp(ξ)) = ξ over random screws with |ω| < π.
    #[test]
    fn se3_log_exp_round_trip(v in proptest::array::uniform3(-0.2f64..0.2), w in proptest::array::uniform3(-1.8f64..1.8)) {
        let xi = Vector6::new(v[0], v[1], v[2], w[0], w[1], w[2]);
        prop_assume!(xi.fixed_rows::<3>(3).norm() < 3.1);
        let back = se3_log(&se3_exp(&xi));
        prop_assert!((back - xi).norm() < 1e-12);
    }
}
