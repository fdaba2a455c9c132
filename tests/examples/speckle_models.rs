//! The two scatterer models side by side on homogeneous speckle (the
//! plane 10 cm from the egg): the envelope's statistics, the mean grey
//! level, and the correlation after elevation and lateral shifts.
//! `cargo run --release -p sonoservo-tests --example speckle_models [SPACING_M]`
//! (default 0.3 mm cells for the points model).

use nalgebra::{Isometry3, Translation3, Vector3};
use sonoservo_geometry::Egg;
use sonoservo_sim::bmode::{BMode, BModeOptions, ConvexArray, Scatterers};
use sonoservo_tests::desired_pose;
use sonoservo_tests::speckle::shifted_correlation;

fn far() -> Isometry3<f64> {
    Isometry3::from(Translation3::new(0.0, 0.0, 0.1)) * desired_pose()
}

/// The probe moved by `d` in its own frame.
fn moved(d: Vector3<f64>) -> Isometry3<f64> {
    Isometry3::from(Translation3::from(-d)) * far()
}

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let spacing: f64 = match std::env::args().nth(1) {
        Some(s) => s.parse()?,
        None => 0.3e-3,
    };
    let egg = Egg::paper();
    for convex in [None, Some(ConvexArray::default())] {
        for scatterers in [Scatterers::Lattice, Scatterers::Points { spacing }] {
            let opts = BModeOptions {
                scatterers,
                convex,
                ..BModeOptions::default()
            };
            let dims = (opts.rows, opts.cols);
            let mut b = BMode::new(opts)?.with_all_cores();
            let mut f = b.frame();
            b.render(&egg, &far(), &mut f)?;
            let a = b.envelope().to_vec();
            let grey = f.data.iter().map(|v| *v as f64).sum::<f64>() / f.data.len() as f64;
            let inner: Vec<f64> = (30..dims.0 - 30)
                .flat_map(|r| (60..dims.1 - 60).map(move |c| (r, c)))
                .map(|(r, c)| a[r * dims.1 + c] as f64)
                .collect();
            let n = inner.len() as f64;
            let m1 = inner.iter().sum::<f64>() / n;
            let m2 = inner.iter().map(|v| v * v).sum::<f64>() / n;
            let db: Vec<f64> = inner.iter().map(|v| 20.0 * v.max(1e-12).log10()).collect();
            let mdb = db.iter().sum::<f64>() / n;
            let sdb = (db.iter().map(|v| (v - mdb).powi(2)).sum::<f64>() / n).sqrt();
            println!(
                "{} array, {scatterers:?}: mean grey {grey:.1}, envelope mean/std {:.3} \
                 (Rayleigh 1.913), log std {sdb:.2} dB (5.57)",
                if convex.is_some() { "convex" } else { "linear" },
                m1 / (m2 - m1 * m1).sqrt()
            );
            let mut curve = Vec::new();
            for mm in [0.01, 0.05, 0.2, 0.4, 0.8, 1.6, 3.0] {
                b.render(&egg, &moved(Vector3::new(0.0, 0.0, mm * 1e-3)), &mut f)?;
                curve.push(format!(
                    "{mm} mm {:.3}",
                    shifted_correlation(&a[..], b.envelope(), dims, 0)
                ));
            }
            println!("  elevation shift: {}", curve.join(", "));
            if convex.is_none() {
                let sx = b.mapping().sx();
                let mut lateral = Vec::new();
                for k in [1usize, 5, 20] {
                    b.render(&egg, &moved(Vector3::new(k as f64 * sx, 0.0, 0.0)), &mut f)?;
                    lateral.push(format!(
                        "{k} px {:.4}",
                        shifted_correlation(&a[..], b.envelope(), dims, k as isize)
                    ));
                }
                println!("  lateral shift, aligned: {}", lateral.join(", "));
                // Shifts of a fraction of a pixel, compared as they are:
                // the PSF (σ 3.8 px laterally) barely moves, so physical
                // speckle barely changes.
                let mut sub = Vec::new();
                for k in [0.1, 0.25, 0.5] {
                    b.render(&egg, &moved(Vector3::new(k * sx, 0.0, 0.0)), &mut f)?;
                    sub.push(format!(
                        "{k} px {:.3}",
                        shifted_correlation(&a[..], b.envelope(), dims, 0)
                    ));
                }
                println!(
                    "  lateral shift by a fraction of a pixel: {}",
                    sub.join(", ")
                );
            }
        }
    }
    Ok(())
}
