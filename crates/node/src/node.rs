//! The servo node: frames and poses in, commands out, safe on the wire.

use std::net::{TcpStream, ToSocketAddrs};
use std::time::{Duration, Instant};

use nalgebra::{Isometry3, Point2, Vector6};
use sonoservo_control::{Residuals, Servo, StopReason};
use sonoservo_features::image::{ContourTracker, ExtractOptions, GrayImage};
use sonoservo_features::{Features, GradientOneOptions, features, gradient_one_fit_ordered};
use sonoservo_geometry::{Egg, PixelMapping, Section, pose::se3_exp, section_coefficients};
use sonoservo_igtl::{Content, DecodeOptions, Header, NdArray, ScalarType, Status};
use sonoservo_sim::measure::FrameSnapshot;
use sonoservo_sim::scenario::MeasurementSpec;
use sonoservo_sim::trace::Trace;
use sonoservo_sim::{Outcome, Record, Run, Scenario, Setup};

use crate::NodeError;
use crate::link::{Link, LinkError, Poll, seconds};
use crate::wire::{pose_from_transform, transform_from_pose};

mod faults;
pub use faults::{Event, Fault};

/// The node's wiring and safety settings.
#[derive(Debug, Clone, PartialEq)]
pub struct NodeOptions {
    /// Device name of the B-mode frames (IMAGE).
    pub image_device: String,
    /// Device name of the probe pose `bMs` (TRANSFORM).
    pub pose_device: String,
    /// Device name of the commanded pose for the next period (TRANSFORM).
    pub command_device: String,
    /// Device name of the commanded twist (NDARRAY of 6 float64: m/s then
    /// rad/s, in the probe frame).
    pub twist_device: String,
    /// Device name of the node's STATUS messages.
    pub status_device: String,
    /// Device name of the operator's click (STRING "u v", pixels): where
    /// to search the section when there is no contour to track.
    pub seed_device: String,
    /// Metres per length unit on the wire (10⁻³: PLUS and 3D Slicer send
    /// millimetres).
    pub unit: f64,
    /// Periods without an image or a pose after which the twist is zeroed.
    pub stale_periods: f64,
    /// The largest change between consecutive poses accepted: m, rad.
    pub max_jump: (f64, f64),
    /// Healthy frames in a row after a fault before the servo resumes.
    pub resume_frames: usize,
    /// First wait before reconnecting; doubled after each failure.
    pub reconnect_first: Duration,
    /// The longest wait between reconnection attempts.
    pub reconnect_max: Duration,
    /// How long to try to reconnect before the run ends.
    pub give_up_after: Duration,
    /// Header version of the messages sent (1 or 2; both are read).
    pub header_version: u16,
    /// The decoder's limits (the largest body accepted).
    pub decode: DecodeOptions,
    /// The first search's seed, pixels (else the peer's `Seed`, else the
    /// section predicted by the estimate).
    pub seed_px: Option<Point2<f64>>,
}

impl Default for NodeOptions {
    fn default() -> Self {
        Self {
            image_device: "Image".into(),
            pose_device: "ProbeToBase".into(),
            command_device: "ProbeToBaseCommand".into(),
            twist_device: "ProbeTwist".into(),
            status_device: "ServoStatus".into(),
            seed_device: "Seed".into(),
            unit: 1e-3,
            stale_periods: 3.0,
            max_jump: (5e-3, 5f64.to_radians()),
            resume_frames: 3,
            reconnect_first: Duration::from_millis(100),
            reconnect_max: Duration::from_secs(2),
            give_up_after: Duration::from_secs(30),
            header_version: 1,
            decode: DecodeOptions::default(),
            seed_px: None,
        }
    }
}

#[derive(Debug, Clone, Copy)]
struct PoseIn {
    timestamp: u64,
    b_m_s: Isometry3<f64>,
}

/// How a session on one connection ended.
enum SessionEnd {
    /// The run is over.
    Done,
    /// The connection is lost: reconnect.
    Lost,
}

/// The servo node (`sonoservo servo --igtl`): a scenario's servo on the
/// frames and poses a peer streams.
#[derive(Debug)]
pub struct Node {
    opts: NodeOptions,
    scenario: Scenario,
    egg: Egg,
    servo: Servo,
    s_star: Features,
    b_m_s_desired: Isometry3<f64>,
    b_m_o: Isometry3<f64>,
    estimate0: Isometry3<f64>,
    contour: bool,
    /// The run's most steps (`Scenario::steps`), resolved once.
    steps: usize,
    fit: GradientOneOptions,
    tracker: ContourTracker,
    dt: f64,
    pose: Option<PoseIn>,
    pose_at: Instant,
    image_ts: Option<u64>,
    image_at: Instant,
    held: Vec<u8>,
    held_frame: Option<(Header, u64)>,
    seed_px: Option<Point2<f64>>,
    fault: Option<(Fault, usize)>,
    heartbeat_at: Instant,
    twist: Vector6<f64>,
    k: usize,
    t0: Option<u64>,
    trace: Trace,
    outcome: Option<Outcome>,
    frames: Vec<FrameSnapshot>,
    /// From the last byte of the last frame's IMAGE received to the first
    /// byte of its command sent.
    pub latency: Option<Duration>,
}

impl Node {
    /// A node running `scenario`'s servo (its egg, desired view, initial
    /// estimate, law, limits and watchdog) with `opts`.
    pub fn new(scenario: &Scenario, opts: NodeOptions) -> Result<Self, NodeError> {
        let Setup {
            model: egg,
            servo,
            s_star,
            b_m_s_desired,
            b_m_o,
            estimate0,
            ..
        } = sonoservo_sim::setup(scenario).map_err(|e| NodeError::Setup(e.to_string()))?;
        let rays = match scenario.measurement {
            MeasurementSpec::Bmode { rays, .. } | MeasurementSpec::NoisyContour { rays, .. } => {
                rays.get()
            }
            MeasurementSpec::Exact => 20,
        };
        let tracker = ContourTracker::new(ExtractOptions {
            rays,
            ..ExtractOptions::default()
        })
        .map_err(|e| NodeError::Setup(e.to_string()))?;
        if !(opts.unit.is_finite() && opts.unit > 0.0 && opts.stale_periods > 0.0) {
            return Err(NodeError::Setup(
                "unit and stale periods must be positive".into(),
            ));
        }
        let now = Instant::now();
        Ok(Self {
            contour: scenario.online() && scenario.residuals() == Residuals::Contour,
            dt: scenario.control.dt.0,
            steps: scenario.steps(),
            trace: Trace::new(scenario.steps()),
            scenario: scenario.clone(),
            seed_px: opts.seed_px,
            opts,
            egg,
            servo,
            s_star,
            b_m_s_desired,
            b_m_o,
            estimate0,
            fit: GradientOneOptions::default(),
            tracker,
            pose: None,
            pose_at: now,
            image_ts: None,
            image_at: now,
            held: Vec::new(),
            held_frame: None,
            fault: None,
            heartbeat_at: now,
            twist: Vector6::zeros(),
            k: 0,
            t0: None,
            outcome: None,
            frames: Vec::new(),
            latency: None,
        })
    }

    /// The twist last commanded (zero while a fault stands).
    pub fn twist(&self) -> Vector6<f64> {
        self.twist
    }

    /// Frames received and stepped (or held) so far.
    pub fn frames(&self) -> usize {
        self.k
    }

    /// Waits up to one period for a message on `link` and handles it: the
    /// loop of [`Node::run`] on a link the caller connected (a test, a
    /// bench). An error means the link is lost.
    pub fn poll(
        &mut self,
        link: &mut Link,
        mut on_record: impl FnMut(&Record) -> bool,
        mut on_event: impl FnMut(&Event),
    ) -> Result<(), LinkError> {
        let period = Duration::from_secs_f64(self.dt);
        if link.poll(Instant::now() + period)? == Poll::Ready {
            self.handle(link, &mut on_record, &mut on_event)?;
        }
        Ok(())
    }

    /// The standing fault, if any.
    pub fn fault(&self) -> Option<&Fault> {
        self.fault.as_ref().map(|(f, _)| f)
    }

    /// Connects to `addr` (reconnecting with back-off when the connection
    /// is lost), runs until the servo converges, stops, reaches the
    /// scenario's step limit or `on_record` returns false, and returns the
    /// run. `on_event` gets one line per connection change and fault.
    pub fn run(
        mut self,
        addr: &str,
        mut on_record: impl FnMut(&Record) -> bool,
        mut on_event: impl FnMut(&Event),
    ) -> Result<Run, NodeError> {
        let mut wait = self.opts.reconnect_first;
        let mut lost_since: Option<Instant> = None;
        while self.outcome.is_none() {
            match connect(addr) {
                Ok(stream) => {
                    let mut link = Link::new(stream, self.opts.decode)
                        .map_err(|e| NodeError::Io(e.to_string()))?;
                    on_event(&Event::Connected(addr.to_string()));
                    wait = self.opts.reconnect_first;
                    lost_since = None;
                    if let SessionEnd::Lost = self.session(&mut link, &mut on_record, &mut on_event)
                    {
                        continue;
                    }
                }
                Err(e) => {
                    let since = *lost_since.get_or_insert_with(Instant::now);
                    if since.elapsed() >= self.opts.give_up_after {
                        self.outcome = Some(Outcome::Failed(format!(
                            "no connection to {addr} for {:.1} s: {e}",
                            since.elapsed().as_secs_f64()
                        )));
                        break;
                    }
                    on_event(&Event::Retrying {
                        addr: addr.to_string(),
                        why: e,
                        wait,
                    });
                    std::thread::sleep(wait);
                    wait = (wait * 2).min(self.opts.reconnect_max);
                }
            }
        }
        Ok(self.finish())
    }

    fn finish(self) -> Run {
        let (records, tally) = self.trace.finish();
        Run {
            scenario: self.scenario,
            records,
            tally,
            timing: Default::default(),
            outcome: self.outcome.unwrap_or(Outcome::IterationLimit),
            b_m_s_desired: self.b_m_s_desired,
            b_m_o_true: self.b_m_o,
            b_m_o_initial: self.estimate0,
            frames: self.frames,
        }
    }

    /// Messages on one connection until the run ends or the link is lost.
    fn session(
        &mut self,
        link: &mut Link,
        on_record: &mut impl FnMut(&Record) -> bool,
        on_event: &mut impl FnMut(&Event),
    ) -> SessionEnd {
        let now = Instant::now();
        (self.image_at, self.pose_at, self.heartbeat_at) = (now, now, now);
        // A new connection first hears that the node stands still.
        if self.fault.is_some() || self.k > 0 {
            let _ = self.send_hold(link, 0);
        }
        let period = Duration::from_secs_f64(self.dt);
        loop {
            let polled = link.poll(Instant::now() + period);
            let handled = match polled {
                Ok(Poll::Ready) => self.handle(link, on_record, on_event),
                Ok(Poll::Timeout) => Ok(()),
                Err(e) => Err(e),
            };
            if let Err(e) = handled {
                if self.outcome.is_some() {
                    return SessionEnd::Done;
                }
                let fault = match e {
                    LinkError::Closed(why) => Fault::Disconnected(why),
                    LinkError::Protocol(why) => Fault::Unframeable(why.to_string()),
                };
                let unframeable = matches!(fault, Fault::Unframeable(_));
                self.enter_fault(link, fault, on_event);
                if self.outcome.is_some() {
                    return SessionEnd::Done;
                }
                if unframeable {
                    // Said so on the old connection; start a clean one.
                    let _ = link.stream().shutdown(std::net::Shutdown::Both);
                }
                return SessionEnd::Lost;
            }
            if self.outcome.is_some() {
                return SessionEnd::Done;
            }
            self.check_staleness(link, on_event);
        }
    }

    /// Zeroes the twist on a stale stream, and repeats the zero each
    /// period while a fault stands.
    fn check_staleness(&mut self, link: &mut Link, on_event: &mut impl FnMut(&Event)) {
        let limit = Duration::from_secs_f64(self.dt * self.opts.stale_periods);
        let now = Instant::now();
        let stale = if now.duration_since(self.image_at) > limit {
            Some("image")
        } else if now.duration_since(self.pose_at) > limit {
            Some("pose")
        } else {
            None
        };
        if let Some(what) = stale {
            let fault = Fault::Stale {
                what,
                periods: self.opts.stale_periods,
            };
            if self.fault.as_ref().is_none_or(|(f, _)| *f != fault) {
                self.enter_fault(link, fault, on_event);
            }
        }
        if self.fault.is_some() && now.duration_since(self.heartbeat_at).as_secs_f64() >= self.dt {
            let ts = self.pose.map_or(0, |p| p.timestamp);
            let _ = self.send_hold(link, ts);
        }
    }

    /// Zero twist, a hold command and a STATUS saying why; the servo
    /// waits for healthy frames.
    fn enter_fault(&mut self, link: &mut Link, fault: Fault, on_event: &mut impl FnMut(&Event)) {
        self.twist = Vector6::zeros();
        on_event(&Event::Fault(fault.clone()));
        let ts = self.pose.map_or(0, |p| p.timestamp);
        let _ = self.send_status(link, fault.status_code(), "Fault", &fault.to_string());
        let _ = self.send_hold(link, ts);
        self.held_frame = None;
        self.fault = Some((fault, 0));
    }

    fn send_status(
        &mut self,
        link: &mut Link,
        code: u16,
        name: &str,
        message: &str,
    ) -> Result<(), LinkError> {
        let st = Status {
            code,
            subcode: 0,
            name,
            message,
        };
        let ts = self.pose.map_or(0, |p| p.timestamp);
        link.send(
            self.opts.header_version,
            &self.opts.status_device,
            ts,
            &Content::Status(st),
        )
    }

    /// The command to stay where the probe is, with a zero twist.
    fn send_hold(&mut self, link: &mut Link, ts: u64) -> Result<(), LinkError> {
        self.heartbeat_at = Instant::now();
        match self.pose {
            Some(p) => self.send_command(link, ts, &p.b_m_s, &Vector6::zeros()),
            None => self.send_twist(link, ts, &Vector6::zeros()),
        }
    }

    /// The commanded pose `bMs·exp(v·dt)` and the twist `v`.
    fn send_command(
        &mut self,
        link: &mut Link,
        ts: u64,
        b_m_s: &Isometry3<f64>,
        twist: &Vector6<f64>,
    ) -> Result<(), LinkError> {
        let target = b_m_s * se3_exp(&(twist * self.dt));
        let t = transform_from_pose(&target, self.opts.unit);
        link.send(
            self.opts.header_version,
            &self.opts.command_device,
            ts,
            &Content::Transform(t),
        )?;
        self.send_twist(link, ts, twist)
    }

    fn send_twist(
        &mut self,
        link: &mut Link,
        ts: u64,
        twist: &Vector6<f64>,
    ) -> Result<(), LinkError> {
        let mut data = [0u8; 48];
        for (c, v) in data.chunks_exact_mut(8).zip(twist.iter()) {
            c.copy_from_slice(&v.to_be_bytes());
        }
        let nd = NdArray {
            scalar: ScalarType::Float64,
            sizes: &6u16.to_be_bytes(),
            data: &data,
        };
        link.send(
            self.opts.header_version,
            &self.opts.twist_device,
            ts,
            &Content::NdArray(nd),
        )
    }
}

fn connect(addr: &str) -> Result<TcpStream, String> {
    let addrs = addr.to_socket_addrs().map_err(|e| e.to_string())?;
    let mut last = format!("{addr}: no address");
    for a in addrs {
        match TcpStream::connect_timeout(&a, Duration::from_secs(1)) {
            Ok(s) => return Ok(s),
            Err(e) => last = e.to_string(),
        }
    }
    Err(last)
}

mod step;
