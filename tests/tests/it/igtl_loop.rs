//! Task 2 on B-mode frames across TCP: the simulated scanner
//! (`sonoservo igtl-sim --lockstep`) and the servo node (`sonoservo servo
//! --igtl`) on localhost end as the in-process run does.

use std::net::TcpListener;

use sonoservo_node::scanner::{Scanner, ScannerOptions};
use sonoservo_node::{Node, NodeOptions};

use sonoservo_sim::{Scenario, run};

fn scenario(name: &str) -> Scenario {
    Scenario::builtin(name).expect("built-in scenario")
}

/// The run over TCP (lockstep) and its final probe pose as the scanner
/// saw it.
fn over_tcp(sc: &Scenario) -> (sonoservo_sim::Run, nalgebra::Isometry3<f64>) {
    let listener = TcpListener::bind("127.0.0.1:0").expect("a local port");
    let addr = listener.local_addr().expect("its address").to_string();
    let mut scanner = Scanner::new(
        sc,
        ScannerOptions {
            lockstep: true,
            ..ScannerOptions::default()
        },
    )
    .expect("a B-mode scenario");
    let server = std::thread::spawn(move || {
        let report = scanner.serve_one(&listener, |_| {}).expect("served");
        (report, scanner.b_m_s())
    });
    let node = Node::new(
        sc,
        NodeOptions {
            // Lockstep: a frame comes when the last command is in, however
            // slow the machine renders it.
            stale_periods: 1e4,
            ..NodeOptions::default()
        },
    )
    .expect("a node");
    let run = node
        .run(&addr, |_| true, |e| eprintln!("node: {e}"))
        .expect("a run");
    let (report, b_m_s) = server.join().expect("the scanner thread");
    assert_eq!(report.refused, 0, "{report:?}");
    (run, b_m_s)
}

#[test]
fn task2_on_images_over_tcp_ends_as_in_process() {
    ends_as_in_process("task2-bmode.toml");
}

/// The convex probe's frames (`scenarios/task2-bmode-convex.toml`), for
/// time in the long studies.
#[test]
#[ignore]
fn task2_on_convex_images_over_tcp_ends_as_in_process() {
    ends_as_in_process("task2-bmode-convex.toml");
}

fn ends_as_in_process(file: &str) {
    let sc = scenario(file);
    let local = run(&sc, |_| {}).expect("in-process run");
    let (remote, b_m_s) = over_tcp(&sc);
    let (a, b) = (local.summary(), remote.summary());
    eprintln!("in-process {a:?}\nover TCP   {b:?}");
    assert_eq!(a.outcome, b.outcome);
    assert!((a.final_translation_error_cm - b.final_translation_error_cm).abs() < 0.05);
    assert!((a.final_rotation_error_deg - b.final_rotation_error_deg).abs() < 0.5);
    // The scanner's probe is where the node's last record says.
    let last = remote.tally.last.expect("records");
    let d = last.b_m_s.inverse() * b_m_s;
    assert!(d.translation.vector.norm() < 1e-3 && d.rotation.angle() < 0.01);
    // Both within the paper's tolerance of the desired view.
    assert!(
        b.final_translation_error_cm < 0.05 && b.final_rotation_error_deg < 0.5,
        "{b:?}"
    );
}

/// How much the end of the in-process run moves when the start moves by
/// a nanometre (the wire's float32 poses move it by about as much): the
/// frames' 8-bit pixels and each ray's strongest edge make the loop's end
/// depend on details far below its tolerance. Both runs still arrive.
#[test]
#[ignore]
fn a_nanometre_at_the_start_moves_the_end_as_much_as_the_wire() {
    let sc = scenario("task2-bmode.toml");
    let mut moved = sc.clone();
    moved.displacement.translation[0] += 1e-7; // cm
    for s in [&sc, &moved] {
        let end = run(s, |_| {}).expect("in-process run").summary();
        eprintln!(
            "{:.4} cm, {:.3}°",
            end.final_translation_error_cm, end.final_rotation_error_deg
        );
        assert!(end.final_translation_error_cm < 0.05 && end.final_rotation_error_deg < 0.5);
    }
}
