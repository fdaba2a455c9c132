//! Runs the LM solver on the MGH problems and the NIST StRD sets and prints
//! what it reaches: the tables of `docs/estimation.md`.
//!
//! `cargo run --release -p sonoservo-tests --example lm_study`

use nalgebra::DVector;
use sonoservo_estimation::{Damping, LmOptions, minimize};
use sonoservo_tests::nist::{Dataset, NIST_SETS, digits, nist_dir};
use sonoservo_tests::problems::mgh_problems;

fn main() {
    for damping in [Damping::Identity, Damping::Marquardt] {
        let opts = LmOptions {
            max_iterations: 2000,
            damping,
            ..LmOptions::default()
        };
        println!("== MGH, damping {damping:?}");
        for mut p in mgh_problems() {
            let x0 = DVector::from_vec(p.x0.clone());
            match minimize(&mut p.problem, x0, &opts) {
                Ok(r) => println!(
                    "{:<32} sumsq {:>12.6e} iters {:>5} res {:>5} jac {:>5} {:?} x {:?}",
                    p.name,
                    2.0 * r.cost,
                    r.iterations,
                    r.residual_evaluations,
                    r.jacobian_evaluations,
                    r.termination,
                    r.x.as_slice()
                        .iter()
                        .map(|v| format!("{v:.6e}"))
                        .collect::<Vec<_>>()
                ),
                Err(e) => println!("{:<32} error {e}", p.name),
            }
        }
        println!(
            "== NIST, damping {damping:?}: digits (min over parameters) / RSS digits / iterations"
        );
        for name in NIST_SETS {
            let d = Dataset::load(&nist_dir().join(format!("{name}.dat"))).expect("dataset");
            let mut line = format!("{name:<10}");
            for (k, start) in d.starts.iter().enumerate() {
                let mut prob = d.problem();
                match minimize(&mut prob, DVector::from_vec(start.clone()), &opts) {
                    Ok(r) => {
                        let pd =
                            r.x.iter()
                                .zip(&d.certified)
                                .map(|(a, b)| digits(*a, *b))
                                .fold(15.0, f64::min);
                        let rd = digits(2.0 * r.cost, d.certified_rss);
                        line += &format!(
                            " | start {}: {pd:5.2} {rd:5.2} {:>5} {:?}",
                            k + 1,
                            r.iterations,
                            r.termination
                        );
                    }
                    Err(e) => line += &format!(" | start {}: error {e}", k + 1),
                }
            }
            println!("{line}");
        }
    }
}
