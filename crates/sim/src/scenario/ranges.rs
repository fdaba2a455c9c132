//! Every numeric scenario key's range, checked once the file is parsed,
//! with the line of the key in the message. The ranges are wide: they keep
//! out what no probe, egg or servo can mean (a gain of 10³⁰⁸, a period of
//! a day, a run of 10¹² steps), not what a user might try.

use sonoservo_geometry::Compact;

use super::{MeasurementSpec, OrNone, Scenario};

/// The most control steps a scenario runs: 10⁷ (four days at 25 frames a
/// second). Memory does not grow with it (`crate::trace`).
pub const MAX_STEPS: usize = 10_000_000;

/// One key's range: `(key, value, low, high, low bound included)`, SI
/// units where the file's units apply.
type Check = (&'static str, f64, f64, f64, bool);

impl Scenario {
    /// The checks, SI values against SI ranges.
    fn range_checks(&self) -> Vec<Check> {
        let (k, a) = (self.units.length.metres(), self.units.angle.radians());
        let c = &self.control;
        let e = &self.estimation;
        let mut v: Vec<Check> = vec![
            ("egg.a", self.egg.a * k, 1e-4, 1.0, true),
            ("egg.b", self.egg.b * k, 1e-4, 1.0, true),
            ("egg.c", self.egg.c * k, 1e-4, 1.0, true),
            ("control.dt", c.dt.0, 0.0, 1.0, false),
            (
                "control.max_iterations",
                c.max_iterations.get() as f64,
                1.0,
                MAX_STEPS as f64,
                true,
            ),
            ("control.convergence", c.convergence.0, 0.0, 1.0, false),
            (
                "estimation.max_iterations",
                e.max_iterations.get() as f64,
                1.0,
                1000.0,
                true,
            ),
        ];
        // The egg's asymmetry d may be 0 (an ellipsoid); Egg::new checks
        // it against a.
        v.push(("egg.d", self.egg.d.abs() * k, 0.0, 1.0, true));
        for (name, p) in [
            ("desired", &self.desired),
            ("object", &self.object),
            ("displacement", &self.displacement),
        ] {
            for t in p.translation {
                v.push((name, t.abs() * k, 0.0, 1.0, true));
            }
            for r in p.rpy {
                v.push((name, r.abs() * a, 0.0, 4.0 * std::f64::consts::PI, true));
            }
        }
        if let Some(m) = &self.model {
            if let Some(egg) = &m.egg {
                v.push(("model.egg", egg.a * k, 1e-4, 1.0, true));
                v.push(("model.egg", egg.b * k, 1e-4, 1.0, true));
                v.push(("model.egg", egg.c * k, 1e-4, 1.0, true));
                v.push(("model.egg", egg.d.abs() * k, 0.0, 1.0, true));
            }
            if let Some(p) = &m.object {
                for t in p.translation {
                    v.push(("model.object", t.abs() * k, 0.0, 1.0, true));
                }
                for r in p.rpy {
                    v.push((
                        "model.object",
                        r.abs() * a,
                        0.0,
                        4.0 * std::f64::consts::PI,
                        true,
                    ));
                }
            }
        }
        if let Some(g) = c.gain {
            v.push(("control.gain", g.0, 0.0, 1000.0, false));
        }
        if let Some(g) = c.adaptive_gain {
            v.push((
                "control.adaptive_gain.at_zero",
                g.at_zero.0,
                0.0,
                1000.0,
                false,
            ));
            v.push((
                "control.adaptive_gain.at_infinity",
                g.at_infinity.0,
                0.0,
                1000.0,
                false,
            ));
            v.push((
                "control.adaptive_gain.slope_at_zero",
                g.slope_at_zero.abs(),
                0.0,
                1e6,
                true,
            ));
        }
        if let Some(w) = e.window {
            v.push(("estimation.window", w.get() as f64, 1.0, 1000.0, true));
        }
        if let Some(h) = e.huber {
            v.push(("estimation.huber", h.0 * k, 0.0, 0.1, false));
        }
        if let Some(OrNone::Some(s)) = e.keyframes {
            v.push((
                "estimation.keyframes.translation",
                s.translation.0 * k,
                0.0,
                0.1,
                false,
            ));
            v.push((
                "estimation.keyframes.rotation",
                s.rotation.0 * a,
                0.0,
                std::f64::consts::PI,
                false,
            ));
        }
        for (spec, t_key, r_key) in [
            (
                c.path_speed,
                "control.path_speed.translation",
                "control.path_speed.rotation",
            ),
            (
                c.arrival,
                "control.arrival.translation",
                "control.arrival.rotation",
            ),
        ] {
            if let Some(s) = spec {
                v.push((t_key, s.translation.0 * k, 0.0, 1.0, false));
                v.push((r_key, s.rotation.0 * a, 0.0, 10.0, false));
            }
        }
        if let Some(OrNone::Some(x)) = c.exploration {
            // A few centimetres and tens of degrees are already a new view,
            // not an exploration of this one.
            v.push((
                "control.exploration.translation",
                x.translation.0 * k,
                0.0,
                0.02,
                false,
            ));
            v.push((
                "control.exploration.rotation",
                x.rotation.0 * a,
                0.0,
                0.35,
                false,
            ));
            v.push((
                "control.exploration.duration",
                x.duration.0,
                0.0,
                60.0,
                false,
            ));
        }
        if let Some(OrNone::Some(g)) = c.section_guard {
            v.push((
                "control.section_guard.min_depth",
                g.min_depth.0,
                0.0,
                1.0,
                false,
            ));
            v.push((
                "control.section_guard.halvings",
                g.halvings as f64,
                0.0,
                64.0,
                true,
            ));
        }
        if let Some(w) = c.watchdog {
            v.push((
                "control.watchdog.growth_steps",
                w.growth_steps as f64,
                0.0,
                MAX_STEPS as f64,
                true,
            ));
            // ∞ switches the velocity stop off; NaN would do so silently.
            let overshoot = if w.max_overshoot == f64::INFINITY {
                1.0
            } else {
                w.max_overshoot
            };
            v.push(("control.watchdog.max_overshoot", overshoot, 1.0, 1e12, true));
            v.push((
                "control.watchdog.hold_frames",
                w.hold_frames as f64,
                0.0,
                MAX_STEPS as f64,
                true,
            ));
        }
        if let MeasurementSpec::Bmode {
            depth_gain_db,
            psf,
            inside_echogenicity,
            point_scatterers,
            ..
        } = &self.measurement
        {
            v.push((
                "measurement.depth_gain_db",
                depth_gain_db.abs(),
                0.0,
                100.0,
                true,
            ));
            // Up to 1 cm: wider is no longer an image of a section.
            if let Some(p) = psf {
                v.push(("measurement.psf.axial", p.axial.0 * k, 0.0, 0.01, false));
                v.push(("measurement.psf.lateral", p.lateral.0 * k, 0.0, 0.01, false));
                // A beam 10 % of the depth wide is already an f-number of
                // about 60: beyond any probe.
                v.push((
                    "measurement.psf.lateral_growth",
                    p.lateral_growth,
                    0.0,
                    0.1,
                    true,
                ));
            }
            if let Some(e) = inside_echogenicity {
                v.push(("measurement.inside_echogenicity", e.0, 0.0, 1.0, false));
            }
            // From 0.1 mm (a frame's cells grow as the spacing's −3rd
            // power) to 1 mm (fewer than 4 scatterers in a resolution cell
            // of the default PSF: no longer fully developed speckle).
            if let Some(s) = point_scatterers {
                v.push(("measurement.point_scatterers", s.0 * k, 1e-4, 1e-3, true));
            }
        }
        if let MeasurementSpec::NoisyContour {
            rays,
            noise_px,
            pixel_size,
            ..
        } = &self.measurement
        {
            v.push((
                "measurement.rays",
                rays.get() as f64,
                1.0,
                crate::measure::MAX_RAYS as f64,
                true,
            ));
            v.push(("measurement.noise_px", *noise_px, 0.0, 100.0, true));
            if let Some(p) = pixel_size {
                v.push(("measurement.pixel_size", p.0 * k, 0.0, 0.01, false));
            }
        }
        v
    }

    /// The first key out of its range: `(key, message)`.
    pub(super) fn check_ranges(&self) -> Result<(), (&'static str, String)> {
        for (key, value, lo, hi, closed) in self.range_checks() {
            let above = if closed { value >= lo } else { value > lo };
            if !(above && value <= hi) {
                let open = if closed { '[' } else { '(' };
                return Err((
                    key,
                    format!(
                        "{} is out of range: must be in {open}{}, {}] (SI units)",
                        Compact(value),
                        Compact(lo),
                        Compact(hi)
                    ),
                ));
            }
        }
        Ok(())
    }
}

/// The line of `key` (`section.name…`) in `text`: the first `name =`
/// after the `[section]` header (or anywhere, when the section is an
/// inline table), if any.
pub(super) fn line_of(text: &str, key: &str) -> Option<usize> {
    let mut parts = key.split('.');
    let section = parts.next().unwrap_or(key);
    let name = parts.next().unwrap_or(section);
    let header = format!("[{section}]");
    let from = text
        .lines()
        .position(|l| l.trim() == header)
        .map_or(0, |i| i + 1);
    text.lines()
        .skip(from)
        .position(|l| {
            let l = l.split('#').next().unwrap_or("");
            l.match_indices(name).any(|(i, _)| {
                let before = l[..i].chars().next_back();
                let after = l[i + name.len()..].trim_start();
                !before.is_some_and(|c| c.is_alphanumeric() || c == '_') && after.starts_with('=')
            })
        })
        .map(|i| from + i + 1)
}
