use super::*;

#[test]
fn keyframes_keep_poses_apart_and_the_newest() {
    let k = Some(KeyframeSpacing {
        translation: 1e-3,
        rotation: 1.0f64.to_radians(),
    });
    let at = |x: f64| Isometry3::translation(x, 0.0, 0.0);
    let sorted = |w: &Window<Isometry3<f64>>| {
        let mut xs: Vec<f64> = w.views.iter().map(|v| v.translation.x * 1e4).collect();
        xs.sort_by(f64::total_cmp);
        xs
    };
    // Steps of 0.4 mm: an image is kept once the next one arrives if it
    // is 1 mm from the keyframe before it; else the next replaces it.
    let mut w: Window<Isometry3<f64>> = Window::new(3);
    for i in 0..12 {
        let p = at(i as f64 * 0.4e-3);
        *w.newest_keyframed(k, |v| *v, || p).0 = p;
    }
    let xs = sorted(&w);
    assert_eq!(xs.len(), 3);
    assert!((xs[2] - 44.0).abs() < 1e-9, "the newest is kept: {xs:?}");
    assert!(xs[1] - xs[0] >= 10.0 - 1e-9, "keyframes 1 mm apart: {xs:?}");
    // Without keyframes: the latest three images.
    let mut w: Window<Isometry3<f64>> = Window::new(3);
    for i in 0..12 {
        let p = at(i as f64 * 0.4e-3);
        *w.newest_keyframed(None, |v| *v, || p).0 = p;
    }
    let xs = sorted(&w);
    assert!(
        (xs[0] - 36.0).abs() < 1e-9 && (xs[2] - 44.0).abs() < 1e-9,
        "{xs:?}"
    );
    // A rotation alone is spacing enough.
    let r = |deg: f64| Isometry3::rotation(nalgebra::Vector3::z() * deg.to_radians());
    let mut w: Window<Isometry3<f64>> = Window::new(3);
    for d in [0.0, 1.5, 3.0] {
        *w.newest_keyframed(k, |v| *v, || r(d)).0 = r(d);
    }
    assert_eq!(w.views.len(), 3);
}

#[test]
fn the_spacing_is_the_probes_own_motion_wherever_the_base_is() {
    use nalgebra::{Translation3, UnitQuaternion, Vector3};
    let (k, near) = (
        KeyframeSpacing {
            translation: 5e-4,
            rotation: 0.5f64.to_radians(),
        },
        KeyframeAverage::default(),
    );
    // A probe half a metre from the robot's base, as on a real arm.
    let b_m_s = Isometry3::from_parts(
        Translation3::new(0.3, -0.35, 0.2),
        UnitQuaternion::from_euler_angles(0.4, -0.2, 1.1),
    );
    let moved = |m: Isometry3<f64>| (b_m_s.inverse(), (b_m_s * m).inverse());
    // A tilt of 0.3° about the probe's own origin: the origin stays.
    let (a, b) = moved(Isometry3::rotation(Vector3::new(
        0.3f64.to_radians(),
        0.0,
        0.0,
    )));
    assert!(!k.apart(&a, &b) && near.within(&a, &b));
    // 0.6 mm along the beam, whatever the turn of the probe in the base.
    let (a, b) = moved(Isometry3::translation(0.0, 6e-4, 0.0));
    assert!(k.apart(&a, &b) && near.within(&a, &b));
    let (a, b) = moved(Isometry3::translation(0.0, 1.2e-3, 0.0));
    assert!(!near.within(&a, &b));
}

#[test]
fn pinned_views_stay_and_the_rest_of_the_window_rotates() {
    let held = |w: &Window<u32>| {
        let mut v = w.views.clone();
        v.sort_unstable();
        v
    };
    // Pinned while the window grows: the first three stay, the other
    // five slots take the newest images.
    let mut w: Window<u32> = Window::new(8);
    for k in 1..=3 {
        *w.newest(|| 0) = k;
    }
    assert_eq!(w.pin(), 3);
    for k in 4..=20 {
        *w.newest(|| 0) = k;
    }
    assert_eq!(held(&w), [1, 2, 3, 16, 17, 18, 19, 20]);
    // Pinned when full, after the ring has turned: the six newest stay,
    // the ring keeps two slots (a quarter), the newest last.
    let mut w: Window<u32> = Window::new(8);
    for k in 1..=11 {
        *w.newest(|| 0) = k;
    }
    assert_eq!(w.pin(), 6);
    assert_eq!(w.pin(), 6, "pinning again changes nothing");
    assert_eq!(held(&w), (4..=11).collect::<Vec<_>>());
    for k in 12..=15 {
        *w.newest(|| 0) = k;
    }
    assert_eq!(held(&w), [4, 5, 6, 7, 8, 9, 14, 15]);
    assert_eq!(w.last_two(), (Some(&15), Some(&14)));
    // Keyframes: the newest slot is replaced while the pose stays, in the
    // ring, never a pinned one.
    let spacing = Some(KeyframeSpacing {
        translation: 1.0,
        rotation: 1.0,
    });
    let mut w: Window<u32> = Window::new(4);
    for k in 1..=2 {
        *w.newest(|| 0) = k;
    }
    w.pin();
    let pose =
        |v: &u32| Isometry3::translation(if *v < 3 { *v as f64 * 10.0 } else { 100.0 }, 0.0, 0.0);
    for k in 3..=9 {
        *w.newest_keyframed(spacing, pose, || 0).0 = k;
    }
    assert_eq!(held(&w)[..2], [1, 2]);
}

#[test]
fn the_sorted_count_of_distinct_views_is_the_pairwise_one() {
    use nalgebra::Vector3;
    use sonoservo_geometry::pose::pose_from_rpy;
    // Views on a few x planes (so that sorting meets ties), some repeated
    // exactly, some within the tolerance, some just outside it in
    // translation or rotation only.
    let mut rng = crate::test_rng::Lcg::new(7);
    let mut next = move || rng.uniform();
    let tol = 1e-6;
    let mut order = Vec::new();
    let mut with_repeats = 0;
    for case in 0..200 {
        let n = 1 + case % 40;
        let mut poses: Vec<Isometry3<f64>> = Vec::with_capacity(n);
        for _ in 0..n {
            let pose = if poses.is_empty() || next() < 0.4 {
                pose_from_rpy(
                    &Vector3::new((next() * 4.0).floor() * 1e-3, next() * 1e-2, next() * 1e-2),
                    &Vector3::new(next(), next(), next()),
                )
            } else {
                let base = poses[(next() * poses.len() as f64) as usize];
                let k = next();
                let (t, r) = if k < 0.25 {
                    (0.0, 0.0)
                } else if k < 0.5 {
                    (0.5 * tol, 0.5 * tol)
                } else if k < 0.75 {
                    (1.5 * tol, 0.0)
                } else {
                    (0.0, 1.5 * tol)
                };
                base * pose_from_rpy(&Vector3::new(t, 0.0, 0.0), &Vector3::new(0.0, r, 0.0))
            };
            poses.push(pose);
        }
        let pairwise = count_distinct(&poses, |p| p, tol);
        assert_eq!(
            count_distinct_sorted(&poses, |p| p, tol, &mut order),
            pairwise,
            "case {case}"
        );
        with_repeats += usize::from(pairwise < n);
    }
    assert!(with_repeats > 100, "{with_repeats}");
}
