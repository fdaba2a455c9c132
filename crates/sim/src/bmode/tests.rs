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
    use super::floor_i64;

    #[test]
    fn floor_by_bits_is_floor() {
        let mut x = 0x2545_f491_4f6c_dd1du64;
        for _ in 0..200_000 {
            x ^= x << 13;
            x ^= x >> 7;
            x ^= x << 17;
            // Values from ±1e-3 to ±1e7, and halves and integers exactly.
            let m = (x >> 11) as f64 / (1u64 << 53) as f64;
            let e = ((x & 0xff) % 11) as i32 - 3;
            let sign = if x & 0x100 == 0 { 1.0 } else { -1.0 };
            for v in [sign * m * 10f64.powi(e), (sign * m * 1e4).round() * 0.5] {
                assert_eq!(floor_i64(v), v.floor() as i64, "{v}");
            }
        }
        for v in [
            0.0,
            -0.0,
            0.5,
            -0.5,
            1.0,
            -1.0,
            2.5,
            -2.5,
            4503599627370495.5,
            -1e15 - 0.5,
            3e15,
            -3e17,
        ] {
            assert_eq!(floor_i64(v), v.floor() as i64, "{v}");
        }
    }
}
