//! The synthesiser's own checks; its speckle statistics are in
//! `tests/tests/it/bmode.rs`.

use super::*;

#[test]
fn db_of_power_matches_libm() {
    let mut worst = 0.0f64;
    let mut p = 1e-30f64;
    while p < 1e8 {
        let exact = 10.0 * p.log10();
        let err = (db_of_power(p as f32) as f64 - exact).abs();
        worst = worst.max(err);
        p *= 1.0137;
    }
    // Measured 7.1e-5 dB, mostly the f32 rounding of the large terms.
    println!("worst error {worst} dB");
    assert!(worst < 2e-4, "worst error {worst} dB");
    assert_eq!(db_of_power(0.0), db_of_power(1e-30));
}

mod floor {
    use super::lattice::floor_i32;

    #[test]
    fn floor_by_bits_is_floor() {
        let mut x = 0x2545_f491_4f6c_dd1du64;
        for _ in 0..200_000 {
            x ^= x << 13;
            x ^= x >> 7;
            x ^= x << 17;
            // Values from ±1e-3 to ±4e6 (the kernel's range is 2²²), and
            // halves and integers exactly.
            let m = (x >> 40) as f32 / (1u32 << 24) as f32;
            let e = ((x & 0xff) % 10) as i32 - 3;
            let sign = if x & 0x100 == 0 { 1.0 } else { -1.0 };
            for v in [
                sign * m * 10f32.powi(e) * 0.6,
                (sign * m * 1e4).round() * 0.5,
            ] {
                assert_eq!(floor_i32(v), v.floor() as i32, "{v}");
            }
        }
        for v in [
            0.0f32,
            -0.0,
            0.5,
            -0.5,
            1.0,
            -1.0,
            2.5,
            -2.5,
            4_194_303.5,
            -4_194_303.5,
            1e-30,
            -1e-30,
        ] {
            assert_eq!(floor_i32(v), v.floor() as i32, "{v}");
        }
    }
}

/// The CPU's widest build of the kernels and the baseline one give the same bytes
/// (no operation is fused or reordered between them), linear and convex.
#[test]
fn every_cpu_gives_the_same_frame() {
    use nalgebra::Vector3;
    use sonoservo_geometry::pose::pose_from_rpy;
    let egg = Egg::paper();
    let s_m_o = pose_from_rpy(
        &Vector3::new(-0.010, -0.040, 0.003),
        &Vector3::new(-20f64, 30.0, -40.0).map(f64::to_radians),
    );
    for convex in [None, Some(ConvexArray::default())] {
        let opts = BModeOptions {
            rows: 200,
            cols: 260,
            convex,
            ..BModeOptions::default()
        };
        let mut portable = BMode::new(opts).unwrap();
        portable.isa = pipeline::Isa::Baseline;
        let mut b = portable.frame();
        portable.render(&egg, &s_m_o, &mut b).unwrap();
        assert!(b.data.iter().any(|v| *v != b.data[0]));
        let mut builds = vec![pipeline::Isa::detect()];
        #[cfg(target_arch = "x86_64")]
        if std::arch::is_x86_feature_detected!("avx2") {
            builds.push(pipeline::Isa::Avx2);
        }
        for isa in builds {
            let mut fast = BMode::new(opts).unwrap();
            fast.isa = isa;
            let mut a = fast.frame();
            fast.render(&egg, &s_m_o, &mut a).unwrap();
            assert_eq!(a, b, "{isa:?}, convex: {}", convex.is_some());
            assert_eq!(fast.envelope(), portable.envelope(), "{isa:?}");
        }
    }
}
