//! `sonoservo servo --igtl` (the servo node) and `sonoservo igtl-sim` (the
//! simulated scanner and robot), over OpenIGTLink.

use std::path::PathBuf;
use std::time::Duration;

use nalgebra::Point2;
use sonoservo_node::scanner::{Scanner, ScannerOptions};
use sonoservo_node::{Node, NodeOptions};
use sonoservo_sim::{Scenario, report};

use crate::args::{list, positive};

/// `sonoservo servo`'s arguments.
#[derive(Debug, clap::Args)]
pub(crate) struct ServoArgs {
    /// The image source and robot: a PLUS server or `sonoservo igtl-sim`.
    #[arg(long, value_name = "HOST:PORT")]
    igtl: String,
    /// The scenario: egg, desired view, initial estimate, law, limits.
    scenario: PathBuf,
    /// The output directory (log.csv, run.json, plots, report.html).
    #[arg(long, default_value = "out")]
    out: PathBuf,
    /// Device name of the B-mode frames (IMAGE, uint8, in the probe frame).
    #[arg(long, default_value = "Image")]
    image_device: String,
    /// Device name of the probe pose bMs (TRANSFORM).
    #[arg(long, default_value = "ProbeToBase")]
    pose_device: String,
    /// Device name of the commanded pose (TRANSFORM).
    #[arg(long, default_value = "ProbeToBaseCommand")]
    command_device: String,
    /// Device name of the twist (NDARRAY of 6 float64: m/s, rad/s).
    #[arg(long, default_value = "ProbeTwist")]
    twist_device: String,
    /// The first search's seed, pixels `U,V` (default: the peer's `Seed`
    /// STRING, else the section the initial estimate predicts).
    #[arg(long, value_name = "U,V", value_parser = list::<2>)]
    seed: Option<[f64; 2]>,
    /// Periods without an image or a pose before the twist is zeroed.
    #[arg(long, default_value_t = 3.0, value_parser = positive)]
    stale_periods: f64,
    /// The largest pose change between two messages accepted, mm.
    #[arg(long, default_value_t = 5.0, value_parser = positive)]
    max_jump_mm: f64,
    /// The largest rotation between two pose messages accepted, degrees.
    #[arg(long, default_value_t = 5.0, value_parser = positive)]
    max_jump_deg: f64,
    /// Header version of the messages sent (1, or 2 of OpenIGTLink 3).
    #[arg(long, default_value_t = 1, value_parser = clap::value_parser!(u16).range(1..=2))]
    header_version: u16,
}

/// Runs the node until the servo ends, and writes the run as `run` does.
pub(crate) fn servo(a: ServoArgs) -> Result<(), String> {
    let sc = Scenario::load(&a.scenario).map_err(|e| e.to_string())?;
    let opts = NodeOptions {
        image_device: a.image_device,
        pose_device: a.pose_device,
        command_device: a.command_device,
        twist_device: a.twist_device,
        seed_px: a.seed.map(|[u, v]| Point2::new(u, v)),
        stale_periods: a.stale_periods,
        max_jump: (a.max_jump_mm * 1e-3, a.max_jump_deg.to_radians()),
        header_version: a.header_version,
        ..NodeOptions::default()
    };
    std::fs::create_dir_all(&a.out).map_err(|e| format!("{}: {e}", a.out.display()))?;
    let folder = report::run_folder(&a.out, &sc.name).map_err(|e| e.to_string())?;
    let mut log = report::LogWriter::create(&folder.join("log.csv")).map_err(|e| e.to_string())?;
    let mut log_error = None;
    let interrupted = std::sync::Arc::new(std::sync::atomic::AtomicBool::new(false));
    {
        let flag = interrupted.clone();
        let _ = ctrlc::set_handler(move || flag.store(true, std::sync::atomic::Ordering::SeqCst));
    }
    let node = Node::new(&sc, opts).map_err(|e| e.to_string())?;
    let run = node
        .run(
            &a.igtl,
            |r| {
                if let Err(e) = log.push(r) {
                    log_error.get_or_insert(e.to_string());
                    return false;
                }
                !interrupted.load(std::sync::atomic::Ordering::SeqCst)
            },
            |e| eprintln!("servo: {e}"),
        )
        .map_err(|e| e.to_string())?;
    if let Some(e) = log_error {
        return Err(e);
    }
    report::write_run(&run, &a.out, true).map_err(|e| e.to_string())?;
    report::write_html(
        std::slice::from_ref(&run),
        &a.out,
        env!("CARGO_PKG_VERSION"),
    )
    .map_err(|e| e.to_string())?;
    println!();
    print!("{}", report::summary_table(&[run.summary()]));
    println!();
    println!("report: {}", a.out.join("report.html").display());
    Ok(())
}

/// `sonoservo igtl-sim`'s arguments.
#[derive(Debug, clap::Args)]
pub(crate) struct SimArgs {
    /// The port to listen on (localhost only unless --host says otherwise).
    #[arg(long, default_value_t = 18944)]
    port: u16,
    /// The address to listen on.
    #[arg(long, default_value = "127.0.0.1")]
    host: String,
    /// The scenario (its measurement must be B-mode frames).
    scenario: PathBuf,
    /// Wait for each command before the next frame (deterministic), instead
    /// of streaming at the scenario's rate.
    #[arg(long)]
    lockstep: bool,
    /// Clients to serve one after the other before exiting.
    #[arg(long, default_value_t = 1)]
    clients: usize,
}

/// Serves the scenario's frames and moves its probe by the commands.
pub(crate) fn sim(a: SimArgs) -> Result<(), String> {
    let sc = Scenario::load(&a.scenario).map_err(|e| e.to_string())?;
    let listener = std::net::TcpListener::bind((a.host.as_str(), a.port))
        .map_err(|e| format!("{}:{}: {e}", a.host, a.port))?;
    let addr = listener.local_addr().map_err(|e| e.to_string())?;
    eprintln!("igtl-sim: {} on {addr}", sc.name);
    for _ in 0..a.clients {
        let mut scanner = Scanner::new(
            &sc,
            ScannerOptions {
                lockstep: a.lockstep,
                command_timeout: Duration::from_secs(60),
                ..ScannerOptions::default()
            },
        )
        .map_err(|e| e.to_string())?;
        let r = scanner
            .serve_one(&listener, |e| eprintln!("igtl-sim: {e}"))
            .map_err(|e| e.to_string())?;
        eprintln!(
            "igtl-sim: {} frames, {} commands applied, {} refused: {}",
            r.frames, r.commands, r.refused, r.ended
        );
    }
    Ok(())
}
