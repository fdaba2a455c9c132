//! From registration to servo on random eggs: each egg and its pose
//! registered from its own B-mode sweep (`registration::bmode_views`),
//! then task 2 on B-mode frames of the true egg, with the registered model
//! (`docs/registration.md`).

use sonoservo_estimation::{RegistrationOptions, register};
use sonoservo_sim::scenario::{EggSpec, MeasurementSpec, ModelSpec, PoseSpec};
use sonoservo_sim::turn::turned_end;
use sonoservo_sim::{Outcome, Rng, Scenario, run};

use crate::bmode_loop::on_two_threads;
use crate::registration::{bmode_views, random_case};

/// 20 random eggs, object poses and desired views; task 2's start from each
/// view; the phantom of the seed; the recommended method (the exploration,
/// then the file's 300 steps of the law). Prints each run and the counts
/// (in the long studies).
#[test]
#[ignore]
fn the_servo_on_registered_random_eggs() {
    let base = Scenario::builtin("task2-bmode.toml").unwrap().recommended();
    let ends = on_two_threads(20, |seed| servo_from_registration(&base, seed));
    let (mut runs, mut goal, mut near, mut turned) = (0, 0, 0, 0);
    for &(failed, t, a, unseen) in ends.iter().filter_map(|(_, e)| e.as_ref()) {
        runs += 1;
        goal += usize::from(!failed && t < 0.05 && a < 0.5);
        near += usize::from(!failed && t < 0.1 && a < 1.0);
        turned += usize::from(!failed && (unseen || (t < 0.05 && a < 0.5)));
    }
    eprintln!(
        "{runs} runs: {goal} within 0.05 cm and 0.5°, {near} within 0.1 cm and 1°, \
         {turned} within 0.05 cm and 0.5° up to a turn about the egg's axis the image cannot see"
    );
    assert!(runs >= 15, "{runs} runs");
    // Below the measured 19 of 20 (docs/registration.md), not the goal of
    // 95 %: it guards against a collapse, with room for rounding.
    assert!(
        near * 10 >= runs * 7,
        "{near} of {runs} within 0.1 cm and 1°"
    );
}

/// Whether a run failed, its end (cm, degrees), and whether it arrived up
/// to a turn about the egg's axis that the image cannot see
/// (`sonoservo_sim::turn`).
type End = (bool, f64, f64, bool);

/// Seed `seed`'s egg registered from its sweep and the servo run on it:
/// whether it failed and its end (cm, degrees); none when too few frames
/// cut the egg or the start's plane misses it.
fn servo_from_registration(base: &Scenario, seed: u64) -> Option<End> {
    let mut rng = Rng::new(seed);
    let (egg, b_m_o, s_m_o) = random_case(&mut rng);
    let views = bmode_views(&egg, &b_m_o, &s_m_o, seed);
    if views.len() < 8 {
        eprintln!("seed {seed}: {} frames cut the egg", views.len());
        return None;
    }
    let r = register(&views, None, &RegistrationOptions::default()).unwrap();
    let mut sc = base.clone();
    let u = sc.units;
    sc.egg = EggSpec::from_egg(&egg, &u);
    sc.object = PoseSpec::from_isometry(&b_m_o.inverse(), &u);
    sc.desired = PoseSpec::from_isometry(&s_m_o, &u);
    if let MeasurementSpec::Bmode { seed: s, .. } = &mut sc.measurement {
        *s = seed;
    }
    sc.model = Some(ModelSpec {
        egg: Some(EggSpec::from_egg(&r.egg, &u)),
        object: Some(PoseSpec::from_isometry(&r.b_m_o.inverse(), &u)),
    });
    sc.estimation.initial = sc.model.and_then(|m| m.object);
    let Ok(done) = run(&sc, |_| {}) else {
        eprintln!("seed {seed}: the start's plane misses the egg");
        return None;
    };
    let end = done.summary();
    let failed = matches!(end.outcome, Outcome::Failed(_));
    let (t, a) = (end.final_translation_error_cm, end.final_rotation_error_deg);
    let last = done.records.last()?;
    let turn = turned_end(&egg, &b_m_o, &s_m_o, &last.b_m_s, sc.arrival());
    eprintln!(
        "seed {seed}: {:?}, {t:.4} cm, {a:.3}°, b/c {:.3}; turned {:.2}°: {:.4} cm, {:.3}°, \
         section moved {:.4} mm",
        end.outcome,
        egg.b() / egg.c(),
        turn.turn.to_degrees(),
        turn.translation_error * 100.0,
        turn.rotation_error.to_degrees(),
        turn.section_change * 1e3
    );
    Some((failed, t, a, turn.unseen_arrival(sc.arrival())))
}
