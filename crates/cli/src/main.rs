//! `sonoservo`: the command line of the sonoservo workspace.
//!
//! - `sonoservo` / `sonoservo run [FILE...] [--out DIR]`: runs scenarios
//!   (default: the paper's built-in tasks 1–3) and writes CSV logs, SVG plots
//!   and `report.html` into `DIR` (default `out/`), then prints a summary.
//! - `sonoservo sweep`: the convergence basin over random starts.
//! - `sonoservo views`: the paper's built-in views (SPEC.md): for the
//!   desired probe pose and each task's initial pose, whether the image
//!   plane cuts the egg, how deeply, and the 9 features.
//! - `sonoservo render`: a synthesised B-mode frame; `sonoservo extract`:
//!   the contour, features and an overlay from a PNG or PGM frame.
//! - `sonoservo inspect`: one egg and probe pose in full: coefficients,
//!   features, `L_s` and its conditioning, as a table or JSON.
//! - `sonoservo register POSES.csv`: the egg and its pose from a sweep of
//!   frames (`sonoservo render --sweep N` writes one).
//! - `sonoservo servo --igtl HOST:PORT SCENARIO`: the servo node over
//!   OpenIGTLink; `sonoservo igtl-sim SCENARIO`: the simulated scanner and
//!   robot as its server (docs/igtl.md).
//! - `sonoservo completions SHELL`: a shell completion script.
//!
//! Lengths on the command line and in the tables are in the paper's
//! centimetres, angles in degrees; the library works in SI. Every error is
//! one line on stderr, `error: …`, and exit code 1.

use std::process::ExitCode;

use clap::{CommandFactory, Parser, Subcommand};

mod args;
mod extract;
mod igtl;
mod inspect;
mod progress;
mod register;
mod render;
mod run;
mod sweep;
mod sweep_views;
mod views;

use nalgebra::{Isometry3, Vector3};
use sonoservo_geometry::pose::pose_from_rpy;

/// Ultrasound image-based visual servoing (Bachta & Krupa, ICRA 2006):
/// runs the paper's tasks and your scenarios, sweeps the convergence
/// basin, renders and reads B-mode frames.
///
/// Without a command, runs the paper's built-in scenarios (`sonoservo run`).
/// Lengths are in cm and angles in degrees (the paper's units); features and
/// L_s are shown for cm, cm/s and rad/s.
#[derive(Debug, Parser)]
#[command(name = "sonoservo", version, about, long_about)]
struct Cli {
    #[command(subcommand)]
    command: Option<Command>,
}

#[derive(Debug, Subcommand)]
enum Command {
    /// Run scenario files (default: the paper's tasks, built in) and write
    /// logs, plots and report.html.
    Run(run::RunArgs),
    /// The convergence basin: random starts for several servo
    /// configurations; a CSV per configuration and a success-rate plot.
    Sweep(sweep::SweepArgs),
    /// The B-mode frame (576x768) the probe sees at a pose.
    Render(render::RenderArgs),
    /// The contour, the fitted cubic's features and an overlay from an 8-bit
    /// grayscale PNG or PGM frame.
    Extract(extract::ExtractArgs),
    /// The paper's desired and initial views: section depth and features
    /// s = a_ij/a30.
    Views,
    /// One view in full: coefficients, features, L_s, singular values.
    Inspect(inspect::InspectArgs),
    /// The egg's shape and pose bMo from a sweep of frames at known probe
    /// poses (a pose CSV): table or JSON, with uncertainties and what the
    /// sweep does not fix.
    Register(register::RegisterArgs),
    /// The servo on a scanner and robot over OpenIGTLink (a PLUS server or
    /// `sonoservo igtl-sim`): frames and poses in, commands out.
    Servo(igtl::ServoArgs),
    /// The simulated scanner and robot as an OpenIGTLink server: B-mode
    /// frames and the probe pose out, commanded poses in.
    IgtlSim(igtl::SimArgs),
    /// A completion script for a shell, on stdout
    /// (`sonoservo completions bash > /etc/bash_completion.d/sonoservo`).
    Completions {
        /// The shell.
        shell: clap_complete::Shell,
    },
}

pub(crate) fn cm(v: [f64; 3]) -> Vector3<f64> {
    Vector3::from(v) * 0.01
}

pub(crate) fn deg(v: [f64; 3]) -> Vector3<f64> {
    Vector3::from(v).map(f64::to_radians)
}

/// SPEC.md's desired pose `sMo*`.
pub(crate) fn desired_pose() -> Isometry3<f64> {
    pose_from_rpy(&cm([-1.0, -4.0, 0.3]), &deg([-20.0, 30.0, -40.0]))
}

/// No backtrace ever reaches the user: a reader that closes the pipe early
/// (`sonoservo views | head`) ends the program quietly, and any other panic
/// is one line that says it is a bug.
fn quiet_panics() {
    std::panic::set_hook(Box::new(|info| {
        let payload = info.payload();
        let msg = payload
            .downcast_ref::<String>()
            .map(String::as_str)
            .or_else(|| payload.downcast_ref::<&str>().copied())
            .unwrap_or("no message");
        if msg.contains("Broken pipe") {
            std::process::exit(0);
        }
        let at = info
            .location()
            .map_or(String::new(), |l| format!(" at {}:{}", l.file(), l.line()));
        eprintln!("error: internal error{at}: {msg} (a bug: please report it)");
    }));
}

fn main() -> ExitCode {
    quiet_panics();
    let cli = match Cli::try_parse() {
        Ok(cli) => cli,
        Err(e) => return args::report_parse_error(&e),
    };
    let result = match cli.command {
        None => run::run(run::RunArgs::default()),
        Some(Command::Run(a)) => run::run(a),
        Some(Command::Sweep(a)) => sweep::run(a),
        Some(Command::Render(a)) => render::run(a),
        Some(Command::Extract(a)) => extract::run(a),
        Some(Command::Views) => views::run(),
        Some(Command::Inspect(a)) => inspect::run(a),
        Some(Command::Register(a)) => register::run(a),
        Some(Command::Servo(a)) => igtl::servo(a),
        Some(Command::IgtlSim(a)) => igtl::sim(a),
        Some(Command::Completions { shell }) => {
            clap_complete::generate(
                shell,
                &mut Cli::command(),
                "sonoservo",
                &mut std::io::stdout(),
            );
            Ok(())
        }
    };
    match result {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("error: {e}");
            ExitCode::FAILURE
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_command_line_is_consistent() {
        Cli::command().debug_assert();
    }
}
