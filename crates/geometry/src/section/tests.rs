use super::*;
use crate::pose::pose_from_rpy;
use approx::assert_relative_eq;

fn desired() -> Isometry3<f64> {
    pose_from_rpy(
        &Vector3::new(-0.010, -0.040, 0.003),
        &Vector3::new(-20f64, 30.0, -40.0).map(f64::to_radians),
    )
}

#[test]
fn coefficients_reproduce_the_egg_function() {
    let egg = Egg::paper();
    let m = desired();
    let f = section_coefficients(&egg, &m).unwrap();
    let map = PlaneMap::new(&m).unwrap();
    for (x, y) in [(0.0, 0.0), (0.01, -0.03), (-0.02, -0.05), (0.005, 0.002)] {
        let p = Point2::new(x, y);
        assert_relative_eq!(
            f.eval(x, y),
            egg.value(&map.to_object(&p)),
            max_relative = 1e-12,
            epsilon = 1e-14
        );
    }
    let u = map.u;
    let a30 = 2.0 * egg.d() / (egg.a() * egg.a())
        * u.x
        * (u.y * u.y / (egg.b() * egg.b()) + u.z * u.z / (egg.c() * egg.c()));
    assert_relative_eq!(f.coeff(3, 0), a30, max_relative = 1e-13);
}

#[test]
fn plane_through_the_centre_is_deep_and_far_plane_misses() {
    let egg = Egg::paper();
    // Image plane = object's (ox, oy) plane, through the widest point.
    let through = Isometry3::identity();
    let s = Section::new(&egg, &through).unwrap();
    assert!(
        s.depth() > 0.99 && s.depth() <= 1.0 + 1e-12,
        "{}",
        s.depth()
    );
    assert!(s.contains(&s.interior_point()));
    // Shifted 3 cm along oz (c = 2.5 cm): misses.
    let far = pose_from_rpy(&Vector3::new(0.0, 0.0, -0.03), &Vector3::zeros());
    assert!(matches!(
        Section::new(&egg, &far),
        Err(GeometryError::PlaneMissesObject { .. })
    ));
    // Exactly tangent at oz = c: grazes, reported as a miss.
    let tangent = pose_from_rpy(&Vector3::new(-0.007, 0.0, -0.025), &Vector3::zeros());
    assert!(matches!(
        Section::new(&egg, &tangent),
        Err(GeometryError::PlaneMissesObject { .. })
    ));
    // Just inside the tangent plane: a small section is found.
    let inside = pose_from_rpy(&Vector3::new(0.0, 0.0, -0.0249), &Vector3::zeros());
    let s = Section::new(&egg, &inside).unwrap();
    let c = s.contour(20, None).unwrap();
    assert!(
        c.points
            .iter()
            .all(|p| s.cubic().eval(p.point.x, p.point.y).abs() < 1e-10)
    );
}

#[test]
fn cross_section_plane_perpendicular_to_the_axis() {
    let egg = Egg::paper();
    // Image plane ⟂ ox at ox = 0.01: image x = oy, image y = oz.
    let rot =
        nalgebra::UnitQuaternion::from_basis_unchecked(&[Vector3::y(), Vector3::z(), Vector3::x()])
            .inverse();
    let s_m_o = Isometry3::from_parts(
        nalgebra::Translation3::from(rot * Vector3::new(-0.01, 0.0, 0.0)),
        rot,
    );
    let map = PlaneMap::new(&s_m_o).unwrap();
    assert_relative_eq!(map.q.x, 0.01, epsilon = 1e-15);
    let s = Section::new(&egg, &s_m_o).unwrap();
    assert_relative_eq!(
        s.depth(),
        egg.section_radius2(0.01).sqrt(),
        max_relative = 1e-12
    );
    assert_eq!(s.cubic().coeff(3, 0), 0.0);
    // Tilted by 1e-9 rad: ox is nearly constant on the plane, the search
    // range is huge, and the answer must not change.
    let tilt = nalgebra::UnitQuaternion::from_scaled_axis(Vector3::new(1e-9, 0.0, 0.0));
    let tilted = Isometry3::from_parts(s_m_o.translation, tilt * s_m_o.rotation);
    let t = Section::new(&egg, &tilted).unwrap();
    assert_relative_eq!(t.depth(), s.depth(), max_relative = 1e-6);
    assert!(t.contains(&t.interior_point()));
}

#[test]
fn contour_points_are_on_the_oval_with_outward_normals() {
    let egg = Egg::paper();
    let s = Section::new(&egg, &desired()).unwrap();
    let c = s.contour(36, None).unwrap();
    let map = s.plane_map();
    for p in &c.points {
        let o = map.to_object(&p.point);
        assert!(egg.value(&o).abs() < 1e-10);
        assert!(s.cubic().eval(p.point.x, p.point.y).abs() < 1e-10);
        assert_relative_eq!(p.normal.norm(), 1.0, epsilon = 1e-12);
        // Outward: stepping along the normal leaves the section.
        assert!(!s.contains(&(p.point + p.normal * 1e-6)));
        assert!(s.contains(&(p.point - p.normal * 1e-6)));
        // On the egg itself (bounded part), not the far branch.
        assert!(o.x.abs() <= egg.a() + 1e-12 && o.y.abs() <= egg.b() + 1e-12);
    }
    // A ray origin outside is rejected.
    assert!(matches!(
        s.contour(20, Some(Point2::new(1.0, 1.0))),
        Err(GeometryError::OriginOutsideSection { .. })
    ));
    assert!(matches!(
        s.contour(3, None),
        Err(GeometryError::TooFewRays { .. })
    ));
}

#[test]
fn non_finite_pose_is_an_error() {
    let mut m = desired();
    m.translation.vector.x = f64::NAN;
    assert!(matches!(
        Section::new(&Egg::paper(), &m),
        Err(GeometryError::NonFinite { .. })
    ));
    assert!(matches!(
        section_coefficients(&Egg::paper(), &m),
        Err(GeometryError::NonFinite { .. })
    ));
}

#[test]
fn gradient_polynomials_match_the_egg_gradient() {
    let egg = Egg::paper();
    let map = PlaneMap::new(&desired()).unwrap();
    let g = map.gradient_polynomials(&egg);
    let f = coefficients_of_map(&egg, &map);
    for (x, y) in [(0.0, 0.0), (0.01, -0.03), (-0.02, -0.05)] {
        let p = Point2::new(x, y);
        let exact = egg.gradient(&map.to_object(&p));
        for i in 0..3 {
            assert_relative_eq!(
                g[i].eval(x, y),
                exact[i],
                max_relative = 1e-12,
                epsilon = 1e-12
            );
        }
        // Along the plane, ∇f·u = ∂F/∂x.
        assert_relative_eq!(
            f.gradient(x, y).x,
            exact.dot(&map.u),
            max_relative = 1e-11,
            epsilon = 1e-10
        );
    }
    assert_relative_eq!(map.normal().norm(), 1.0, epsilon = 1e-15);
    // The shared entry point gives the same numbers, bit for bit.
    assert_eq!(map.coefficients_and_gradients(&egg), (f, g));
}
