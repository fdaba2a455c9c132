//! Studies that outgrow one machine: a sweep's samples split into shards
//! that run apart (a batch scheduler's array job), and the shards' CSV
//! files merged back into the outputs of one run.
//!
//! A shard `K/N` runs the samples whose index is `K − 1` modulo `N`, and
//! writes each configuration's CSV as the whole sweep would (the same rows
//! for the same samples) with a [`Manifest`]. [`merge`] reads the shards'
//! rows, checks that they are the whole study once, and orders them by
//! sample; the tables and plots are made from those rows, merged or not,
//! so a merged study is the one-machine study, row for row.

use std::path::Path;
use std::str::FromStr;

use serde::{Deserialize, Serialize};

use super::{Class, binned_rates, relative_size};
use crate::SimError;

/// Shard `index` of `count` (`index` from 1).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
pub struct Shard {
    /// Which, from 1.
    pub index: usize,
    /// Of how many.
    pub count: usize,
}

impl Shard {
    /// The whole study.
    pub const ALL: Shard = Shard { index: 1, count: 1 };

    /// Whether sample `i` is this shard's.
    pub fn contains(&self, i: usize) -> bool {
        i % self.count == self.index - 1
    }
}

impl FromStr for Shard {
    type Err = String;

    /// `K/N`, `1 ≤ K ≤ N`.
    fn from_str(s: &str) -> Result<Self, String> {
        let bad = || format!("{s:?} is not a shard K/N with 1 <= K <= N");
        let (k, n) = s.split_once('/').ok_or_else(bad)?;
        let (index, count) = (
            k.trim().parse().map_err(|_| bad())?,
            n.trim().parse().map_err(|_| bad())?,
        );
        if index == 0 || index > count {
            return Err(bad());
        }
        Ok(Self { index, count })
    }
}

impl std::fmt::Display for Shard {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(f, "{}/{}", self.index, self.count)
    }
}

/// What a shard ran: the study (as its command states it), the shard,
/// and the configurations, one CSV each. Written as `shard.json` beside
/// the CSVs.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Manifest {
    /// `"starts"` or `"random-views"`.
    pub kind: String,
    /// The study's parameters (its spec and steps), compared between
    /// shards.
    pub study: serde_json::Value,
    /// Samples in the whole study.
    pub samples: usize,
    /// This shard.
    pub shard: Shard,
    /// The configurations, in order.
    pub configs: Vec<String>,
}

/// One sample's row of a sweep CSV, with what the tables need.
#[derive(Debug, Clone, PartialEq)]
pub struct Row {
    /// The sample's index (the first column).
    pub sample: usize,
    /// How it ended.
    pub class: Class,
    /// The start's translation (m) and rotation (rad).
    pub start: (f64, f64),
    /// The largest commanded ‖v‖ and ‖ω‖, when the CSV has them.
    pub peaks: Option<(f64, f64)>,
    /// Whether the end arrived up to a turn about the egg's axis that the
    /// image cannot see ([`crate::turn`]), when the CSV says.
    pub unseen_turn: Option<bool>,
    /// The row as written.
    pub line: String,
}

/// A sweep CSV: its header and rows.
#[derive(Debug, Clone, PartialEq)]
pub struct Table {
    /// The header line.
    pub header: String,
    /// The rows, by sample.
    pub rows: Vec<Row>,
}

impl Table {
    /// Reads a CSV that [`super::csv`] or the random-view sweep wrote.
    pub fn parse(origin: &str, text: &str) -> Result<Self, SimError> {
        let err = |line: usize, message: String| SimError::Scenario {
            file: origin.to_string(),
            message: format!("line {line}: {message}"),
        };
        let mut lines = text.lines();
        let header = lines.next().ok_or_else(|| err(1, "empty".into()))?;
        let names: Vec<&str> = header.split(',').collect();
        let col = |options: &[&str]| names.iter().position(|n| options.contains(n));
        let (Some(class), Some(t), Some(r)) = (
            col(&["class"]),
            col(&["translation_m", "start_translation_m"]),
            col(&["rotation_rad", "start_rotation_rad"]),
        ) else {
            return Err(err(1, "not a sweep CSV header".into()));
        };
        let peaks = col(&["peak_linear_m_s"]).zip(col(&["peak_angular_rad_s"]));
        let unseen = col(&["unseen_turn_arrival"]);
        let mut rows = Vec::new();
        for (i, line) in lines.enumerate() {
            let f: Vec<&str> = line.split(',').collect();
            if f.len() != names.len() {
                return Err(err(
                    i + 2,
                    format!("{} fields, {} expected", f.len(), names.len()),
                ));
            }
            let num = |c: usize| {
                f[c].parse::<f64>()
                    .map_err(|_| err(i + 2, format!("{:?} is not a number", f[c])))
            };
            rows.push(Row {
                sample: f[0]
                    .parse()
                    .map_err(|_| err(i + 2, format!("{:?} is not a sample index", f[0])))?,
                class: Class::ALL
                    .into_iter()
                    .find(|c| c.name() == f[class])
                    .ok_or_else(|| err(i + 2, format!("unknown class {:?}", f[class])))?,
                start: (num(t)?, num(r)?),
                peaks: match peaks {
                    Some((a, b)) => Some((num(a)?, num(b)?)),
                    None => None,
                },
                unseen_turn: match unseen {
                    Some(c) => Some(
                        f[c].parse::<bool>()
                            .map_err(|_| err(i + 2, format!("{:?} is not true or false", f[c])))?,
                    ),
                    None => None,
                },
                line: line.to_string(),
            });
        }
        Ok(Self {
            header: header.to_string(),
            rows,
        })
    }

    /// The CSV text (header, then the rows in order).
    pub fn text(&self) -> String {
        let mut s = String::with_capacity(self.header.len() + 1 + self.rows.len() * 200);
        s.push_str(&self.header);
        s.push('\n');
        for r in &self.rows {
            s.push_str(&r.line);
            s.push('\n');
        }
        s
    }

    /// Successes over the samples whose initial plane meets the egg.
    pub fn success_rate(&self) -> f64 {
        super::rate_of(self.rows.iter().map(|r| r.class))
    }

    /// Successes, or ends the image cannot tell from the desired view
    /// (within the arrival tolerance of it turned about the egg's axis by
    /// a turn that moves the section by at most
    /// [`crate::turn::UNSEEN_SECTION_CHANGE`]), over the samples whose
    /// initial plane meets the egg; `None` when the CSV does not say.
    pub fn success_up_to_unseen_turn(&self) -> Option<f64> {
        let mut classes = Vec::with_capacity(self.rows.len());
        for r in &self.rows {
            let unseen = r.unseen_turn?;
            classes.push(if unseen && r.class != Class::PlaneMisses {
                Class::Settled
            } else {
                r.class
            });
        }
        Some(super::rate_of(classes))
    }

    /// Counts per class, in [`Class::ALL`]'s order.
    pub fn counts(&self) -> Vec<(Class, usize)> {
        super::count_classes(self.rows.iter().map(|r| r.class))
    }

    /// Success rate per bin of the start's relative size (see
    /// [`super::rate_by_size`]), `max_translation` and `max_rotation` the
    /// study's largest start.
    pub fn rate_by_size(
        &self,
        max_translation: f64,
        max_rotation: f64,
        bins: usize,
    ) -> Vec<(f64, f64, usize)> {
        let runs: Vec<(Class, f64)> = self
            .rows
            .iter()
            .map(|r| {
                let size = relative_size(r.start.0, r.start.1, max_translation, max_rotation);
                (r.class, size)
            })
            .collect();
        binned_rates(&runs, bins)
    }

    /// The largest peaks over the rows (0 without peak columns).
    pub fn peaks(&self) -> (f64, f64) {
        self.rows
            .iter()
            .filter_map(|r| r.peaks)
            .fold((0.0, 0.0), |(a, b), (x, y)| {
                (f64::max(a, x), f64::max(b, y))
            })
    }
}

/// The shards in `dirs` (each holding a `shard.json` and its CSVs) as one
/// study: its manifest (shard 1/1) and, per configuration, the rows of
/// every shard by sample. An error when the shards are not of one study,
/// a shard is missing or repeated, or the rows are not each sample once.
pub fn merge(dirs: &[&Path]) -> Result<(Manifest, Vec<(String, Table)>), SimError> {
    let io = |p: &Path, e: std::io::Error| SimError::Io {
        path: p.display().to_string(),
        message: e.to_string(),
    };
    let mut manifests = Vec::new();
    for d in dirs {
        let p = d.join("shard.json");
        let text = std::fs::read_to_string(&p).map_err(|e| io(&p, e))?;
        let m: Manifest = serde_json::from_str(&text).map_err(|e| SimError::Scenario {
            file: p.display().to_string(),
            message: e.to_string(),
        })?;
        manifests.push((*d, m));
    }
    let Some((_, first)) = manifests.first().cloned() else {
        return Err(SimError::Invalid("no shards to merge".into()));
    };
    let n = first.shard.count;
    let mut seen = vec![false; n];
    for (d, m) in &manifests {
        let same = m.kind == first.kind
            && m.study == first.study
            && m.samples == first.samples
            && m.configs == first.configs
            && m.shard.count == n;
        if !same {
            return Err(SimError::Invalid(format!(
                "{}: shard {} is not of the same study as {}",
                d.display(),
                m.shard,
                first.shard
            )));
        }
        if std::mem::replace(&mut seen[m.shard.index - 1], true) {
            return Err(SimError::Invalid(format!("shard {} given twice", m.shard)));
        }
    }
    if let Some(k) = seen.iter().position(|s| !s) {
        return Err(SimError::Invalid(format!("shard {}/{n} is missing", k + 1)));
    }
    let mut out = Vec::new();
    for name in &first.configs {
        let mut merged: Option<Table> = None;
        for (d, _) in &manifests {
            let p = d.join(format!("{name}.csv"));
            let text = std::fs::read_to_string(&p).map_err(|e| io(&p, e))?;
            let t = Table::parse(&p.display().to_string(), &text)?;
            match &mut merged {
                None => merged = Some(t),
                Some(m) if m.header == t.header => m.rows.extend(t.rows),
                Some(_) => {
                    return Err(SimError::Invalid(format!(
                        "{}: another header",
                        p.display()
                    )));
                }
            }
        }
        let mut t = merged.ok_or_else(|| SimError::Invalid("no shards".into()))?;
        t.rows.sort_by_key(|r| r.sample);
        let whole =
            t.rows.len() == first.samples && t.rows.iter().enumerate().all(|(i, r)| r.sample == i);
        if !whole {
            return Err(SimError::Invalid(format!(
                "{name}: the shards' rows are not samples 0 to {} once each",
                first.samples.saturating_sub(1)
            )));
        }
        out.push((name.clone(), t));
    }
    Ok((
        Manifest {
            shard: Shard::ALL,
            ..first
        },
        out,
    ))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn shards_cover_every_sample_once() {
        let shards: Vec<Shard> = (1..=4).map(|k| format!("{k}/4").parse().unwrap()).collect();
        for i in 0..100 {
            assert_eq!(shards.iter().filter(|s| s.contains(i)).count(), 1);
        }
        for bad in ["0/4", "5/4", "4", "a/b", "1/0"] {
            assert!(bad.parse::<Shard>().is_err(), "{bad}");
        }
    }

    #[test]
    fn a_csv_reads_back_to_its_text() {
        let text = "start,translation_m,rotation_rad,class,iterations\n0,1e-2,2e-1,converged,10\n1,5e-3,1e-1,plane_misses,0\n";
        let t = Table::parse("t.csv", text).unwrap();
        assert_eq!(t.text(), text);
        assert_eq!(t.rows[1].class, Class::PlaneMisses);
        assert_eq!(t.rows[0].start, (1e-2, 2e-1));
        assert!(Table::parse("t.csv", "start,class\n0,converged\n").is_err());
        assert!(Table::parse("t.csv", &text.replace("converged", "maybe")).is_err());
    }

    #[test]
    fn ends_up_to_an_unseen_turn_count_as_arrivals_where_the_csv_says() {
        let head = "sample,start_translation_m,start_rotation_rad,class";
        let text = format!(
            "{head},unseen_turn_arrival\n0,0,0,settled,false\n1,0,0,iteration_limit,true\n\
             2,0,0,iteration_limit,false\n3,0,0,plane_misses,true\n"
        );
        let t = Table::parse("t.csv", &text).unwrap();
        assert!((t.success_rate() - 1.0 / 3.0).abs() < 1e-12);
        assert_eq!(t.success_up_to_unseen_turn(), Some(2.0 / 3.0));
        let plain = Table::parse("t.csv", &format!("{head}\n0,0,0,settled\n")).unwrap();
        assert_eq!(plain.success_up_to_unseen_turn(), None);
        assert!(Table::parse("t.csv", &text.replace("true", "yes")).is_err());
    }
}
