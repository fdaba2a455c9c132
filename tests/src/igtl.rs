//! A servo node on localhost with a peer that replays frames of the
//! task-2 path: the node's allocation test and latency bench.

use std::net::{TcpListener, TcpStream};
use std::thread::JoinHandle;

use nalgebra::Isometry3;
use sonoservo_igtl::DecodeOptions;
use sonoservo_node::scanner::{ScannerOptions, replay};
use sonoservo_node::{Link, LinkError, Node, NodeOptions};
use sonoservo_sim::bmode::Frame;
use sonoservo_sim::measure::Measurement;
use sonoservo_sim::{Scenario, runner, setup};

/// The replaying peer's thread.
pub type Peer = JoinHandle<Result<(), LinkError>>;

/// `scenarios/task2-bmode.toml` with no step limit in reach and no
/// convergence: every frame is a full step.
pub fn endless_task2_bmode() -> Result<Scenario, String> {
    let mut sc = Scenario::builtin("task2-bmode.toml").map_err(|e| e.to_string())?;
    sc.control.max_iterations = std::num::NonZeroUsize::new(1_000_000).ok_or("zero")?;
    sc.control.convergence.0 = 0.0;
    Ok(sc)
}

/// A node for `sc` connected to a peer thread that replays `n` frames
/// 0.17 mm apart along the task-2 path, back and forth, `count` frames in
/// all (each after the last one's command).
pub fn node_with_replaying_peer(
    sc: &Scenario,
    n: usize,
    count: usize,
) -> Result<(Node, Link, Peer), String> {
    let frames = task2_frames(sc, n)?;
    let listener = TcpListener::bind("127.0.0.1:0").map_err(|e| e.to_string())?;
    let addr = listener.local_addr().map_err(|e| e.to_string())?;
    let dt = sc.control.dt.0;
    let peer = std::thread::spawn(move || {
        let (stream, _) = listener
            .accept()
            .map_err(|e| LinkError::Closed(e.to_string()))?;
        let mut link = Link::new(stream, DecodeOptions::default())
            .map_err(|e| LinkError::Closed(e.to_string()))?;
        replay(&mut link, &ScannerOptions::default(), &frames, dt, count)
    });
    let stream = TcpStream::connect(addr).map_err(|e| e.to_string())?;
    let link = Link::new(stream, DecodeOptions::default()).map_err(|e| e.to_string())?;
    let node = Node::new(
        sc,
        NodeOptions {
            // The peer renders nothing, but a bench's pauses are long.
            stale_periods: 1e6,
            // The operator's click: the first frame's section.
            seed_px: Some(seed_px(sc)?),
            ..NodeOptions::default()
        },
    )
    .map_err(|e| e.to_string())?;
    Ok((node, link, peer))
}

/// `n` frames 0.17 mm apart along the task-2 path from its start, with
/// their probe poses.
pub fn task2_frames(sc: &Scenario, n: usize) -> Result<Vec<(Frame, Isometry3<f64>)>, String> {
    let s = setup(sc).map_err(|e| e.to_string())?;
    let Measurement::Image(mut t) = runner::measurement(sc).map_err(|e| e.to_string())? else {
        return Err("a B-mode scenario is needed".into());
    };
    let mut frames = Vec::new();
    for i in 0..n {
        let b_m_s = s.b_m_s_start.lerp_slerp(&s.b_m_s_desired, 0.01 * i as f64);
        let mut f = t.synth.frame();
        t.synth
            .render(&s.egg, &(b_m_s.inverse() * s.b_m_o), &mut f)
            .map_err(|e| e.to_string())?;
        frames.push((f, b_m_s));
    }
    Ok(frames)
}

/// The first frame's section interior, pixels.
pub fn seed_px(sc: &Scenario) -> Result<nalgebra::Point2<f64>, String> {
    let s = setup(sc).map_err(|e| e.to_string())?;
    let Measurement::Image(t) = runner::measurement(sc).map_err(|e| e.to_string())? else {
        return Err("a B-mode scenario is needed".into());
    };
    let section = sonoservo_geometry::Section::new(&s.egg, &(s.b_m_s_start.inverse() * s.b_m_o))
        .map_err(|e| e.to_string())?;
    Ok(t.frame.mapping.to_pixel(&section.interior_point()))
}
