//! The simulated scanner and robot as an OpenIGTLink server (`sonoservo
//! igtl-sim`): B-mode frames of the scenario's egg as IMAGE and the probe
//! pose as TRANSFORM, and the probe moved to the poses it is sent.

use std::net::TcpListener;
use std::time::{Duration, Instant};

use nalgebra::{Isometry3, Point2};
use sonoservo_geometry::{Egg, Section};
use sonoservo_igtl::{Content, DecodeOptions, Image, ScalarType, Text};
use sonoservo_sim::Scenario;
use sonoservo_sim::bmode::{BMode, Frame};
use sonoservo_sim::measure::Measurement;

use crate::link::{Link, LinkError, Poll, timestamp};
use crate::wire::{image_matrix, pose_from_transform, transform_from_pose};
use crate::{Event, NodeError};

/// The simulated scanner's settings.
#[derive(Debug, Clone, PartialEq)]
pub struct ScannerOptions {
    /// Wait for each command before the next frame (deterministic runs),
    /// instead of streaming at the scenario's rate.
    pub lockstep: bool,
    /// Device names: frames, probe pose, commanded pose, operator's click.
    pub image_device: String,
    /// See `image_device`.
    pub pose_device: String,
    /// See `image_device`.
    pub command_device: String,
    /// See `image_device`.
    pub seed_device: String,
    /// Metres per length unit on the wire (10⁻³: millimetres).
    pub unit: f64,
    /// Header version of the messages sent.
    pub header_version: u16,
    /// The most frames to stream (default: the scenario's step limit).
    pub max_frames: Option<usize>,
    /// The robot refuses a commanded pose further than this from where the
    /// probe is: m, rad.
    pub max_move: (f64, f64),
    /// In lockstep, how long to wait for a command before giving up.
    pub command_timeout: Duration,
}

impl Default for ScannerOptions {
    fn default() -> Self {
        Self {
            lockstep: false,
            image_device: "Image".into(),
            pose_device: "ProbeToBase".into(),
            command_device: "ProbeToBaseCommand".into(),
            seed_device: "Seed".into(),
            unit: 1e-3,
            header_version: 1,
            max_frames: None,
            max_move: (5e-3, 5f64.to_radians()),
            command_timeout: Duration::from_secs(60),
        }
    }
}

/// What a session streamed.
#[derive(Debug, Clone, PartialEq)]
pub struct ScannerReport {
    /// Frames sent.
    pub frames: usize,
    /// Commands applied.
    pub commands: usize,
    /// Commands refused (too far from the probe's pose, not a pose).
    pub refused: usize,
    /// The probe's pose at the end.
    pub b_m_s: Isometry3<f64>,
    /// Why the session ended.
    pub ended: String,
}

/// The scenario's scanner and robot: its egg at its true pose, the probe
/// at the scenario's start.
#[derive(Debug)]
pub struct Scanner {
    opts: ScannerOptions,
    egg: Egg,
    b_m_o: Isometry3<f64>,
    b_m_s: Isometry3<f64>,
    synth: BMode,
    frame: Frame,
    dt: f64,
    max_frames: usize,
}

impl Scanner {
    /// A scanner for `scenario`, whose measurement must be B-mode frames.
    pub fn new(scenario: &Scenario, opts: ScannerOptions) -> Result<Self, NodeError> {
        let setup = sonoservo_sim::setup(scenario).map_err(|e| NodeError::Setup(e.to_string()))?;
        let Measurement::Image(t) = sonoservo_sim::runner::measurement(scenario)
            .map_err(|e| NodeError::Setup(e.to_string()))?
        else {
            return Err(NodeError::Setup(
                "the simulated scanner streams B-mode frames: the scenario's measurement must be kind = \"bmode\"".into(),
            ));
        };
        let t = *t;
        Ok(Self {
            max_frames: opts.max_frames.unwrap_or(scenario.steps()),
            opts,
            egg: setup.egg,
            b_m_o: setup.b_m_o,
            b_m_s: setup.b_m_s_start,
            synth: t.synth,
            frame: t.frame,
            dt: scenario.control.dt.0,
        })
    }

    /// The probe's pose now.
    pub fn b_m_s(&self) -> Isometry3<f64> {
        self.b_m_s
    }

    /// Serves one client of `listener` until it disconnects or the frames
    /// run out.
    pub fn serve_one(
        &mut self,
        listener: &TcpListener,
        mut on_event: impl FnMut(&Event),
    ) -> Result<ScannerReport, NodeError> {
        let (stream, peer) = listener
            .accept()
            .map_err(|e| NodeError::Io(e.to_string()))?;
        let mut link = Link::new(stream, DecodeOptions::default())
            .map_err(|e| NodeError::Io(e.to_string()))?;
        on_event(&Event::Connected(peer.to_string()));
        let mut report = ScannerReport {
            frames: 0,
            commands: 0,
            refused: 0,
            b_m_s: self.b_m_s,
            ended: String::new(),
        };
        let period = Duration::from_secs_f64(self.dt);
        let mut next = Instant::now();
        let ended = loop {
            if report.frames == self.max_frames {
                break format!("{} frames sent", report.frames);
            }
            let ts = timestamp(report.frames as f64 * self.dt);
            if let Err(e) = self.send_frame(&mut link, ts) {
                break e;
            }
            report.frames += 1;
            next += period;
            let got = if self.opts.lockstep {
                self.await_command(
                    &mut link,
                    Instant::now() + self.opts.command_timeout,
                    Some(ts),
                )
            } else {
                // Apply what arrives until the next frame is due.
                self.await_command(&mut link, next, None)
            };
            match got {
                Ok(Some(true)) => report.commands += 1,
                Ok(Some(false)) => report.refused += 1,
                Ok(None) if self.opts.lockstep => break "no command in time".into(),
                Ok(None) => {}
                Err(LinkError::Closed(why)) => break format!("client left ({why})"),
                Err(e) => break e.to_string(),
            }
            if !self.opts.lockstep {
                let now = Instant::now();
                if next > now {
                    std::thread::sleep(next - now);
                } else {
                    next = now;
                }
            }
        };
        report.b_m_s = self.b_m_s;
        report.ended = ended;
        Ok(report)
    }

    /// The frame at the probe's pose, with the operator's click (the
    /// section's interior).
    fn send_frame(&mut self, link: &mut Link, ts: u64) -> Result<(), String> {
        let s_m_o = self.b_m_s.inverse() * self.b_m_o;
        self.synth
            .render(&self.egg, &s_m_o, &mut self.frame)
            .map_err(|e| e.to_string())?;
        let seed = Section::new(&self.egg, &s_m_o)
            .ok()
            .map(|s| self.frame.mapping.to_pixel(&s.interior_point()));
        send_frame(link, &self.opts, ts, &self.frame, &self.b_m_s, seed).map_err(|e| e.to_string())
    }

    /// Reads until the command for the frame of timestamp `frame` arrives
    /// (`Some(applied)`) or `deadline` (`None`); without `frame` (free
    /// running), every command before the deadline is applied and the last
    /// one reported.
    fn await_command(
        &mut self,
        link: &mut Link,
        deadline: Instant,
        frame: Option<u64>,
    ) -> Result<Option<bool>, LinkError> {
        let mut last = None;
        loop {
            match link.poll(deadline)? {
                Poll::Timeout => return Ok(last),
                Poll::Ready => {}
            }
            let Some(h) = link.header() else { continue };
            if h.type_str() != "TRANSFORM"
                || h.device_str() != self.opts.command_device
                || frame.is_some_and(|ts| h.timestamp != ts)
            {
                continue;
            }
            let applied = match link.message() {
                Some(Ok(m)) => match m.content {
                    Content::Transform(t) => self.apply(&t),
                    _ => false,
                },
                _ => false,
            };
            last = Some(applied);
            if frame.is_some() {
                return Ok(last);
            }
        }
    }

    /// Moves the probe to a commanded pose, unless it is too far.
    fn apply(&mut self, t: &sonoservo_igtl::Transform) -> bool {
        let Ok(target) = pose_from_transform(t, self.opts.unit) else {
            return false;
        };
        let d = self.b_m_s.inverse() * target;
        if d.translation.vector.norm() > self.opts.max_move.0
            || d.rotation.angle() > self.opts.max_move.1
        {
            return false;
        }
        self.b_m_s = target;
        true
    }
}

/// Sends one frame: the operator's click (`seed`, pixels, when given), the
/// probe pose `bMs`, then the image (so that the image's last byte is the
/// frame's last).
pub fn send_frame(
    link: &mut Link,
    opts: &ScannerOptions,
    ts: u64,
    frame: &Frame,
    b_m_s: &Isometry3<f64>,
    seed: Option<Point2<f64>>,
) -> Result<(), LinkError> {
    let v = opts.header_version;
    if let Some(px) = seed {
        let text = format!("{} {}", px.x, px.y);
        let seed = Text {
            encoding: 3,
            bytes: text.as_bytes(),
        };
        link.send(v, &opts.seed_device, ts, &Content::Text(seed))?;
    }
    let pose = transform_from_pose(b_m_s, opts.unit);
    link.send(v, &opts.pose_device, ts, &Content::Transform(pose))?;
    let image = Image {
        components: 1,
        scalar: ScalarType::Uint8,
        big_endian: true,
        ras: true,
        size: [frame.cols as u16, frame.rows as u16, 1],
        matrix: image_matrix(&frame.mapping, frame.cols, frame.rows, opts.unit),
        offset: [0; 3],
        subvolume: [frame.cols as u16, frame.rows as u16, 1],
        data: &frame.data,
    };
    link.send(v, &opts.image_device, ts, &Content::Image(image))
}

/// A peer that replays recorded frames with their poses, back and forth
/// (0, 1, …, n−1, n−2, …), `count` frames, each sent when the command for
/// the last one has arrived: a recorded session played to a node, and the
/// node's latency bench and allocation test.
pub fn replay(
    link: &mut Link,
    opts: &ScannerOptions,
    frames: &[(Frame, Isometry3<f64>)],
    dt: f64,
    count: usize,
) -> Result<(), LinkError> {
    let n = frames.len();
    for k in 0..count {
        let i = match n {
            0 => return Ok(()),
            1 => 0,
            _ => {
                let p = k % (2 * n - 2);
                if p < n { p } else { 2 * n - 2 - p }
            }
        };
        let ts = timestamp(k as f64 * dt);
        let (frame, b_m_s) = &frames[i];
        send_frame(link, opts, ts, frame, b_m_s, None)?;
        let deadline = Instant::now() + opts.command_timeout;
        loop {
            if link.poll(deadline)? == Poll::Timeout {
                return Err(LinkError::Closed("no command in time".into()));
            }
            if let Some(h) = link.header()
                && h.type_str() == "TRANSFORM"
                && h.device_str() == opts.command_device
                && h.timestamp == ts
            {
                break;
            }
        }
    }
    Ok(())
}
