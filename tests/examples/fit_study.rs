//! The measurements behind `docs/features.md` and the defaults of
//! `GradientOneOptions`: feature error of the fits against the weight μ and
//! the form of the gradient rows, on exact and ±1 px noisy contour points.
//!
//! `cargo run --release -p sonoservo-tests --example fit_study`

use nalgebra::Point2;
use sonoservo_features::{
    Features, FitReport, GradientForm, GradientOneOptions, algebraic_fit, convert_length_unit,
    features, gradient_one_fit, gradient_one_fit_ordered,
};
use sonoservo_geometry::{Contour, Egg, Section};
use sonoservo_tests::{Rng, desired_pose};

const MUS: [f64; 7] = [1.0, 1e-2, 1e-4, 1e-6, 1e-10, 1e-14, 0.0];

fn rel(fit: Result<FitReport, sonoservo_features::FeatureError>, truth: &Features) -> String {
    match fit.and_then(|f| features(&f.cubic)) {
        Ok(s) => format!("{:9.2e}", (s - truth).norm() / truth.norm()),
        Err(_) => format!("{:>9}", "error"),
    }
}

/// Median and 90th percentile of ‖Δs‖ (cm units) over 400 noisy trials.
fn noisy(
    contour: &Contour,
    truth_cm: &Features,
    fit: impl Fn(&[Point2<f64>]) -> Option<Features>,
) -> (f64, f64) {
    let mut rng = Rng::new(2006);
    let mut errs: Vec<f64> = (0..400)
        .map(|_| {
            let pts: Vec<_> = contour
                .points
                .iter()
                .map(|p| {
                    Point2::new(
                        p.point.x + rng.range(-1e-4, 1e-4),
                        p.point.y + rng.range(-1e-4, 1e-4),
                    )
                })
                .collect();
            fit(&pts).map_or(f64::INFINITY, |s| {
                (convert_length_unit(&s, 0.01) - truth_cm).norm()
            })
        })
        .collect();
    errs.sort_by(f64::total_cmp);
    (errs[200], errs[360])
}

fn main() {
    let section =
        Section::new(&Egg::paper(), &desired_pose()).expect("the desired view cuts the egg");
    let truth = features(section.cubic()).expect("a30 is far from 0 there");
    let truth_cm = convert_length_unit(&truth, 0.01);
    let c20 = section.contour(20, None).expect("contour");
    let pts: Vec<_> = c20.points.iter().map(|p| p.point).collect();
    let nrm: Vec<_> = c20.points.iter().map(|p| p.normal).collect();

    println!("Exact points, 20 rays, paper egg at the desired pose: relative feature error");
    println!(
        "{:>8} | {:>9} {:>9} | {:>9} {:>9}",
        "mu", "full/n", "full/est", "split/n", "split/est"
    );
    for mu in MUS {
        let full = GradientOneOptions {
            mu,
            ridge: 0.0,
            form: GradientForm::Full,
        };
        let split = GradientOneOptions {
            mu,
            ridge: 0.0,
            form: GradientForm::Split,
        };
        println!(
            "{mu:>8.0e} | {} {} | {} {}",
            rel(gradient_one_fit(&pts, &nrm, &full), &truth),
            rel(gradient_one_fit_ordered(&pts, &full), &truth),
            rel(gradient_one_fit(&pts, &nrm, &split), &truth),
            rel(gradient_one_fit_ordered(&pts, &split), &truth),
        );
    }
    println!("algebraic fit: {}", rel(algebraic_fit(&pts), &truth));
    println!("(n: exact normals; est: normals estimated from the ordered points)");
    println!();
    println!("±1 px uniform noise (1 px = 0.01 cm), 400 trials: |ds| in cm units, median / p90");
    for rays in [20usize, 60, 180] {
        let contour = section.contour(rays, None).expect("contour");
        for mu in MUS {
            for form in [GradientForm::Full, GradientForm::Split] {
                if form == GradientForm::Full && mu == 0.0 {
                    continue;
                }
                let o = GradientOneOptions {
                    mu,
                    ridge: 0.0,
                    form,
                };
                let (m, p) = noisy(&contour, &truth_cm, |q| {
                    features(&gradient_one_fit_ordered(q, &o).ok()?.cubic).ok()
                });
                println!("rays {rays:>3}  {form:?} mu {mu:>6.0e}: {m:8.3} / {p:8.3}");
            }
        }
        let (m, p) = noisy(&contour, &truth_cm, |q| {
            features(&algebraic_fit(q).ok()?.cubic).ok()
        });
        println!("rays {rays:>3}  algebraic        : {m:8.3} / {p:8.3}");
    }
}
