//! One message in: a pose, a seed, or a frame that steps the servo.

use super::*;
use sonoservo_features::FeatureError;
use sonoservo_igtl::decode_with_crc;
use sonoservo_sim::image_io::GrayFrame;

impl Node {
    /// The ready message of `link`: only the node's devices are read,
    /// anything else (a robot's STATUS, other images) is passed over.
    pub(super) fn handle(
        &mut self,
        link: &mut Link,
        on_record: &mut impl FnMut(&Record) -> bool,
        on_event: &mut impl FnMut(&Event),
    ) -> Result<(), LinkError> {
        let Some(h) = link.header().copied() else {
            return Ok(());
        };
        let (ty, device) = (h.type_str(), h.device_str());
        let image = ty == "IMAGE" && device == self.opts.image_device;
        let pose = ty == "TRANSFORM" && device == self.opts.pose_device;
        let seed = ty == "STRING" && device == self.opts.seed_device;
        if !(image || pose || seed) {
            return Ok(());
        }
        let content = match link.message() {
            Some(Ok(m)) => m.content,
            Some(Err(e)) => {
                let fault = Fault::BadMessage(format!("{ty} {device}: {e}"));
                self.enter_fault(link, fault, on_event);
                return Ok(());
            }
            None => return Ok(()),
        };
        match content {
            Content::Text(t) if seed => {
                self.seed_px = std::str::from_utf8(t.bytes).ok().and_then(parse_pixel);
                Ok(())
            }
            Content::Transform(t) if pose => {
                let b_m_s = match pose_from_transform(&t, self.opts.unit) {
                    Ok(p) => p,
                    Err(e) => {
                        self.enter_fault(link, Fault::BadMessage(e.to_string()), on_event);
                        return Ok(());
                    }
                };
                self.on_pose(link, h.timestamp, b_m_s, on_record, on_event)
            }
            Content::Image(_) if image => {
                match self.image_ts {
                    Some(last) if h.timestamp < last => {
                        let fault = Fault::OutOfOrder {
                            device: device.to_string(),
                        };
                        self.enter_fault(link, fault, on_event);
                        return Ok(());
                    }
                    Some(last) if h.timestamp == last => return Ok(()),
                    _ => {}
                }
                self.image_ts = Some(h.timestamp);
                self.image_at = Instant::now();
                // The frame is kept by swapping buffers, not copied.
                self.held_frame = link.take_body(&mut self.held);
                if self.pose_matches() {
                    self.step(link, on_record, on_event)?;
                }
                Ok(())
            }
            _ => Ok(()),
        }
    }

    fn on_pose(
        &mut self,
        link: &mut Link,
        ts: u64,
        b_m_s: Isometry3<f64>,
        on_record: &mut impl FnMut(&Record) -> bool,
        on_event: &mut impl FnMut(&Event),
    ) -> Result<(), LinkError> {
        if let Some(last) = self.pose {
            if ts < last.timestamp {
                let device = self.opts.pose_device.clone();
                self.enter_fault(link, Fault::OutOfOrder { device }, on_event);
                return Ok(());
            }
            let d = last.b_m_s.inverse() * b_m_s;
            let (dt, dr) = (d.translation.vector.norm(), d.rotation.angle());
            self.pose = Some(PoseIn {
                timestamp: ts,
                b_m_s,
            });
            self.pose_at = Instant::now();
            if dt > self.opts.max_jump.0 || dr > self.opts.max_jump.1 {
                let fault = Fault::PoseJump {
                    translation: dt,
                    rotation: dr,
                };
                self.enter_fault(link, fault, on_event);
                return Ok(());
            }
        } else {
            self.pose = Some(PoseIn {
                timestamp: ts,
                b_m_s,
            });
            self.pose_at = Instant::now();
        }
        if self.pose_matches() {
            self.step(link, on_record, on_event)?;
        }
        Ok(())
    }

    /// Whether the held frame and the last pose were taken together (their
    /// timestamps within half a period).
    fn pose_matches(&self) -> bool {
        match (&self.held_frame, &self.pose) {
            (Some((h, _)), Some(p)) => {
                let (a, b) = (seconds(h.timestamp), seconds(p.timestamp));
                (a - b).abs() <= self.dt / 2.0
            }
            _ => false,
        }
    }

    /// The held frame at the last pose: the contour found, the servo
    /// stepped (or held, while a fault stands), the command sent.
    fn step(
        &mut self,
        link: &mut Link,
        on_record: &mut impl FnMut(&Record) -> bool,
        on_event: &mut impl FnMut(&Event),
    ) -> Result<(), LinkError> {
        let (Some((h, crc)), Some(pose)) = (self.held_frame.take(), self.pose) else {
            return Ok(());
        };
        let held = std::mem::take(&mut self.held);
        let result = self.step_on(&held, &h, crc, &pose, link, on_record, on_event);
        self.held = held;
        result
    }

    #[allow(clippy::too_many_arguments)]
    fn step_on(
        &mut self,
        body: &[u8],
        h: &Header,
        crc: u64,
        pose: &PoseIn,
        link: &mut Link,
        on_record: &mut impl FnMut(&Record) -> bool,
        on_event: &mut impl FnMut(&Event),
    ) -> Result<(), LinkError> {
        let frame = decode_with_crc(h, &body[..h.body_size as usize], crc)
            .map_err(|e| NodeError::BadMessage(format!("IMAGE: {e}")))
            .and_then(|m| match m.content {
                Content::Image(img) => crate::wire::frame_of(&img, self.opts.unit),
                _ => Err(NodeError::BadMessage("IMAGE: not an image".into())),
            });
        let (image, mapping) = match frame {
            Ok(f) => f,
            Err(e) => {
                self.enter_fault(link, Fault::BadMessage(e.to_string()), on_event);
                return Ok(());
            }
        };
        let s_m_b = pose.b_m_s.inverse();
        let t0 = *self.t0.get_or_insert(h.timestamp);
        let (k, time) = (self.k, seconds(h.timestamp.saturating_sub(t0)));
        self.k += 1;
        let (egg, seed_px, b_m_o) = (self.egg, self.seed_px, self.servo.b_m_o());
        // The operator's click, else the section the estimate predicts.
        let seed = || -> Result<Point2<f64>, FeatureError> {
            match seed_px {
                Some(px) => Ok(mapping.to_metric(&px)),
                None => Ok(Section::new(&egg, &(s_m_b * b_m_o))?.interior_point()),
            }
        };
        let found = self.tracker.find(&image, &mapping, seed).is_ok();
        if let Some((_, good)) = &mut self.fault {
            // Frames while a fault stands keep the track, not the servo.
            *good += usize::from(found);
            if *good < self.opts.resume_frames {
                self.record_hold(k, time, pose, on_record);
                return self.send_hold(link, h.timestamp);
            }
            self.fault = None;
            self.servo.reset();
            on_event(&Event::Resumed { iteration: k });
        }
        let mut measured = None;
        let points = found.then(|| self.tracker.points());
        let cmd = match points {
            Some(points) if self.contour => self.servo.command(None, Some(points), &s_m_b),
            Some(points) => {
                measured = gradient_one_fit_ordered(points, &self.fit)
                    .ok()
                    .and_then(|f| features(&f.cubic).ok());
                self.servo.command(measured.as_ref(), None, &s_m_b)
            }
            None => self.servo.command(None, None, &s_m_b),
        };
        if k == 0 {
            self.snapshot(k, &image, &mapping);
        }
        let twist = match (cmd.stop, cmd.output) {
            (Some(StopReason::Holding { .. } | StopReason::Coasting { .. }), _) => {
                self.twist = cmd.twist;
                self.record_hold(k, time, pose, on_record);
                cmd.twist
            }
            (None, Some(out)) => {
                let s = measured.unwrap_or_else(|| {
                    section_coefficients(&self.egg, &(s_m_b * out.b_m_o))
                        .ok()
                        .and_then(|c| features(&c).ok())
                        .unwrap_or(Features::repeat(f64::NAN))
                });
                let rec = Record::of_step(
                    k,
                    time,
                    &out,
                    (s, self.s_star),
                    pose.b_m_s,
                    (&self.b_m_s_desired, &self.b_m_o),
                );
                self.trace.push(rec);
                let go_on = on_record(&rec);
                let (tol_t, tol_r) = self.scenario.arrival();
                let arrived =
                    rec.pose_translation_error <= tol_t && rec.pose_rotation_error <= tol_r;
                if out.converged {
                    self.outcome = Some(if arrived {
                        Outcome::Converged
                    } else {
                        Outcome::FalseConvergence
                    });
                } else if !go_on {
                    self.outcome = Some(Outcome::Interrupted);
                } else if k + 1 == self.steps {
                    self.outcome = Some(if arrived {
                        Outcome::Settled
                    } else {
                        Outcome::IterationLimit
                    });
                }
                out.twist
            }
            (stop, _) => {
                let why = stop.map_or("no output".to_string(), |r| r.to_string());
                self.outcome = Some(Outcome::Failed(format!(
                    "iteration {k}: servo stopped, zero twist: {why}"
                )));
                Vector6::zeros()
            }
        };
        if let Some(outcome) = self.outcome.clone() {
            let line = format!("{outcome:?}");
            self.snapshot(k, &image, &mapping);
            self.twist = Vector6::zeros();
            on_event(&Event::Ended(line.clone()));
            // The STATUS first: a lockstep peer may close once it has the
            // hold command. The run is over either way.
            let code = if outcome.arrived() { 1 } else { 2 };
            let _ = self.send_status(link, code, "Ended", &line);
            let _ = self.send_hold(link, h.timestamp);
            return Ok(());
        }
        self.twist = twist;
        self.latency = link.received_at.map(|r| r.elapsed());
        self.heartbeat_at = Instant::now();
        self.send_command(link, h.timestamp, &pose.b_m_s, &twist)
    }

    /// A step without the law (held frame, fault): the last record's image
    /// values at this time, with this pose and twist.
    fn record_hold(
        &mut self,
        k: usize,
        time: f64,
        pose: &PoseIn,
        on_record: &mut impl FnMut(&Record) -> bool,
    ) {
        let Some(prev) = self.trace.tally.last else {
            return;
        };
        let rec = prev.held(k, time, self.twist, pose.b_m_s, &self.b_m_s_desired);
        self.trace.push(rec);
        if !on_record(&rec) {
            self.outcome = Some(Outcome::Interrupted);
        }
    }

    /// The frame and its contour, for the report (the first and the last).
    fn snapshot(&mut self, k: usize, image: &GrayImage<'_>, mapping: &PixelMapping) {
        let points = self.tracker.points().to_vec();
        self.frames.push(FrameSnapshot {
            iteration: k,
            frame: GrayFrame {
                width: image.width,
                height: image.height,
                data: image.data.to_vec(),
            },
            mapping: *mapping,
            cubic: gradient_one_fit_ordered(&points, &self.fit)
                .ok()
                .map(|f| f.cubic),
            points,
        });
    }
}

/// "u v" in pixels.
fn parse_pixel(s: &str) -> Option<Point2<f64>> {
    let mut it = s.split_whitespace().map(str::parse::<f64>);
    match (it.next(), it.next(), it.next()) {
        (Some(Ok(u)), Some(Ok(v)), None) if u.is_finite() && v.is_finite() => {
            Some(Point2::new(u, v))
        }
        _ => None,
    }
}
