//! The image sweep's first starts on both scatterer models: a built-in
//! B-mode scenario, as shipped or with the recommended method, run from
//! the sweep's random starts (seed 1, up to 2 cm and 20°) on the lattice
//! and on point scatterers (0.3 mm cells), and the runs within 0.05 cm
//! and 0.5° of the desired view.
//! `cargo run --release -p sonoservo-tests --example points_sweep -- [STARTS] [FILE] [--recommended]`
//! (defaults 24, task2-bmode.toml).

use sonoservo_sim::Scenario;
use sonoservo_sim::scenario::{MeasurementSpec, Positive};
use sonoservo_sim::sweep::{Class, SweepSpec, starts, sweep};

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let args: Vec<String> = std::env::args().skip(1).collect();
    let recommended = args.iter().any(|a| a == "--recommended");
    let mut plain = args.iter().filter(|a| !a.starts_with("--"));
    let n: usize = plain.next().map_or(Ok(24), |s| s.parse())?;
    let file = plain.next().map_or("task2-bmode.toml", |s| s.as_str());
    let spec = SweepSpec {
        starts: n,
        max_translation: 0.02,
        max_rotation: 20f64.to_radians(),
        seed: 1,
    };
    let from = starts(&spec);
    for points in [false, true] {
        let mut s = Scenario::builtin(file)?;
        if recommended {
            s = s.recommended();
        }
        if let (
            true,
            MeasurementSpec::Bmode {
                point_scatterers, ..
            },
        ) = (points, &mut s.measurement)
        {
            // The scenario's length unit is the centimetre.
            *point_scatterers = Some(Positive(0.03));
        }
        let model = if points { "points" } else { "lattice" };
        let (mut within, mut runs) = (0, 0);
        for r in sweep(&s, &from)? {
            if r.class == Class::PlaneMisses {
                continue;
            }
            runs += 1;
            let (t, rot) = (
                r.final_translation_error,
                r.final_rotation_error.to_degrees(),
            );
            within += usize::from(t <= 5e-4 && rot <= 0.5);
            println!(
                "{model} start {}: {:?}, {:.3} mm, {rot:.2}°",
                r.start.index,
                r.class,
                t * 1e3
            );
        }
        println!("{model}, {file}: {within} of {runs} within 0.05 cm and 0.5°");
    }
    Ok(())
}
