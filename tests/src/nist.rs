//! The NIST StRD nonlinear regression files: parsed as they are (model
//! formula, starting values, certified values, data), with the model turned
//! into an expression evaluated by automatic differentiation.

use std::path::Path;

use crate::ad::{Dual, MAX_PARAMS};
use crate::problems::AdProblem;

/// An expression of the NIST model language.
#[derive(Debug, Clone)]
pub enum Expr {
    /// A number.
    Num(f64),
    /// Parameter `b{i+1}`.
    Param(usize),
    /// Predictor `x` (0) or `x1`, `x2`, …
    Var(usize),
    /// `a + b`, `a − b`, `a · b`, `a / b`, `a ** b`.
    Bin(char, Box<Expr>, Box<Expr>),
    /// `−a`.
    Neg(Box<Expr>),
    /// A function call.
    Call(String, Box<Expr>),
}

impl Expr {
    /// Value and parameter derivatives at parameters `b` and predictors `x`.
    pub fn eval(&self, b: &[Dual], x: &[f64]) -> Result<Dual, String> {
        Ok(match self {
            Expr::Num(v) => Dual::c(*v),
            Expr::Param(i) => *b
                .get(*i)
                .ok_or_else(|| format!("no parameter b{}", i + 1))?,
            Expr::Var(i) => Dual::c(*x.get(*i).ok_or_else(|| format!("no predictor {i}"))?),
            Expr::Neg(a) => -a.eval(b, x)?,
            Expr::Bin(op, l, r) => {
                let (l, r) = (l.eval(b, x)?, r.eval(b, x)?);
                match op {
                    '+' => l + r,
                    '-' => l - r,
                    '*' => l * r,
                    '/' => l / r,
                    '^' => l.pow(r),
                    _ => return Err(format!("operator {op}")),
                }
            }
            Expr::Call(f, a) => {
                let a = a.eval(b, x)?;
                match f.as_str() {
                    "exp" => a.exp(),
                    "log" => a.ln(),
                    "sin" => a.sin(),
                    "cos" => a.cos(),
                    "arctan" => a.atan(),
                    "sqrt" => a.sqrt(),
                    _ => return Err(format!("function {f}")),
                }
            }
        })
    }
}

#[derive(Debug, Clone, PartialEq)]
enum Tok {
    Num(f64),
    Id(String),
    Op(char),
    Open,
    Close,
}

fn tokenize(s: &str) -> Result<Vec<Tok>, String> {
    let c: Vec<char> = s.chars().collect();
    let mut out = Vec::new();
    let mut i = 0;
    while i < c.len() {
        let ch = c[i];
        if ch.is_whitespace() {
            i += 1;
        } else if ch.is_ascii_digit() || ch == '.' {
            let start = i;
            while i < c.len() && (c[i].is_ascii_digit() || c[i] == '.') {
                i += 1;
            }
            if i < c.len()
                && (c[i] == 'E' || c[i] == 'e')
                && i + 1 < c.len()
                && (c[i + 1].is_ascii_digit() || c[i + 1] == '+' || c[i + 1] == '-')
            {
                i += 2;
                while i < c.len() && c[i].is_ascii_digit() {
                    i += 1;
                }
            }
            let t: String = c[start..i].iter().collect();
            out.push(Tok::Num(t.parse().map_err(|_| format!("bad number {t}"))?));
        } else if ch.is_ascii_alphabetic() {
            let start = i;
            while i < c.len() && c[i].is_ascii_alphanumeric() {
                i += 1;
            }
            out.push(Tok::Id(c[start..i].iter().collect()));
        } else if ch == '*' && i + 1 < c.len() && c[i + 1] == '*' {
            out.push(Tok::Op('^'));
            i += 2;
        } else if "+-*/".contains(ch) {
            out.push(Tok::Op(ch));
            i += 1;
        } else if ch == '(' || ch == '[' {
            out.push(Tok::Open);
            i += 1;
        } else if ch == ')' || ch == ']' {
            out.push(Tok::Close);
            i += 1;
        } else {
            return Err(format!("unexpected character {ch:?} in {s:?}"));
        }
    }
    Ok(out)
}

struct Parser {
    t: Vec<Tok>,
    p: usize,
}

impl Parser {
    fn peek(&self) -> Option<&Tok> {
        self.t.get(self.p)
    }
    fn next(&mut self) -> Option<Tok> {
        let t = self.t.get(self.p).cloned();
        self.p += 1;
        t
    }
    fn expr(&mut self) -> Result<Expr, String> {
        let mut l = self.term()?;
        while let Some(Tok::Op(op @ ('+' | '-'))) = self.peek().cloned() {
            self.p += 1;
            l = Expr::Bin(op, Box::new(l), Box::new(self.term()?));
        }
        Ok(l)
    }
    fn term(&mut self) -> Result<Expr, String> {
        let mut l = self.unary()?;
        while let Some(Tok::Op(op @ ('*' | '/'))) = self.peek().cloned() {
            self.p += 1;
            l = Expr::Bin(op, Box::new(l), Box::new(self.unary()?));
        }
        Ok(l)
    }
    fn unary(&mut self) -> Result<Expr, String> {
        if let Some(Tok::Op('-')) = self.peek() {
            self.p += 1;
            return Ok(Expr::Neg(Box::new(self.unary()?)));
        }
        if let Some(Tok::Op('+')) = self.peek() {
            self.p += 1;
            return self.unary();
        }
        self.power()
    }
    fn power(&mut self) -> Result<Expr, String> {
        let base = self.atom()?;
        if let Some(Tok::Op('^')) = self.peek() {
            self.p += 1;
            return Ok(Expr::Bin('^', Box::new(base), Box::new(self.unary()?)));
        }
        Ok(base)
    }
    fn atom(&mut self) -> Result<Expr, String> {
        match self.next() {
            Some(Tok::Num(v)) => Ok(Expr::Num(v)),
            Some(Tok::Open) => {
                let e = self.expr()?;
                match self.next() {
                    Some(Tok::Close) => Ok(e),
                    t => Err(format!("expected a closing bracket, got {t:?}")),
                }
            }
            Some(Tok::Id(id)) => {
                if let Some(Tok::Open) = self.peek() {
                    self.p += 1;
                    let e = self.expr()?;
                    return match self.next() {
                        Some(Tok::Close) => Ok(Expr::Call(id, Box::new(e))),
                        t => Err(format!(
                            "expected a closing bracket after {id}(…), got {t:?}"
                        )),
                    };
                }
                if id == "pi" {
                    return Ok(Expr::Num(std::f64::consts::PI));
                }
                if id == "x" {
                    return Ok(Expr::Var(0));
                }
                if let Some(k) = id.strip_prefix('x').and_then(|k| k.parse::<usize>().ok()) {
                    return Ok(Expr::Var(k.saturating_sub(1)));
                }
                if let Some(k) = id.strip_prefix('b').and_then(|k| k.parse::<usize>().ok())
                    && (1..=MAX_PARAMS).contains(&k)
                {
                    return Ok(Expr::Param(k - 1));
                }
                Err(format!("unknown name {id}"))
            }
            t => Err(format!("unexpected {t:?}")),
        }
    }
}

/// Parses a model right-hand side, such as `b1*(1-exp[-b2*x])`.
pub fn parse_expr(s: &str) -> Result<Expr, String> {
    let mut p = Parser {
        t: tokenize(s)?,
        p: 0,
    };
    let e = p.expr()?;
    if p.p != p.t.len() {
        return Err(format!("trailing input in {s:?}"));
    }
    Ok(e)
}

/// One NIST StRD dataset.
#[derive(Debug, Clone)]
pub struct Dataset {
    /// Its name.
    pub name: String,
    /// The model's right-hand side.
    pub model: Expr,
    /// The model's text as read.
    pub model_text: String,
    /// Whether the response is `log[y]` rather than `y`.
    pub log_response: bool,
    /// Starting values 1 and 2.
    pub starts: [Vec<f64>; 2],
    /// Certified parameter values.
    pub certified: Vec<f64>,
    /// Certified residual sum of squares.
    pub certified_rss: f64,
    /// Observations: response, then predictors.
    pub data: Vec<(f64, Vec<f64>)>,
}

impl Dataset {
    /// Reads and parses one `.dat` file.
    pub fn load(path: &Path) -> Result<Self, String> {
        let text = std::fs::read_to_string(path).map_err(|e| format!("{}: {e}", path.display()))?;
        let name = path
            .file_stem()
            .map(|s| s.to_string_lossy().into_owned())
            .unwrap_or_default();
        Self::parse(&name, &text).map_err(|e| format!("{name}: {e}"))
    }

    /// Parses the text of a `.dat` file.
    pub fn parse(name: &str, text: &str) -> Result<Self, String> {
        let lines: Vec<&str> = text.lines().collect();
        let model_at = lines
            .iter()
            .position(|l| l.starts_with("Model:"))
            .ok_or("no Model: section")?;
        // The equation starts at the line `y = …` or `log[y] = …` and runs to a blank line.
        let eq_at = (model_at..lines.len())
            .find(|&i| {
                let t = lines[i].trim_start();
                (t.starts_with("y ") || t.starts_with("y=") || t.starts_with("log[y]"))
                    && t.contains('=')
            })
            .ok_or("no model equation")?;
        let mut eq = String::new();
        for l in &lines[eq_at..] {
            if l.trim().is_empty() {
                break;
            }
            eq.push(' ');
            eq.push_str(l.trim());
        }
        let (lhs, rhs) = eq.split_once('=').ok_or("no = in the model")?;
        let rhs = rhs.trim();
        let rhs = rhs
            .strip_suffix('e')
            .map(str::trim_end)
            .and_then(|r| r.strip_suffix('+'))
            .ok_or("model does not end in + e")?;
        let log_response = lhs.trim() == "log[y]";
        let model = parse_expr(rhs)?;
        let mut starts = [Vec::new(), Vec::new()];
        let mut certified = Vec::new();
        for l in &lines {
            let t = l.trim_start();
            if let Some((b, rest)) = t.split_once('=') {
                let b = b.trim();
                if b.len() >= 2 && b.starts_with('b') && b[1..].parse::<usize>().is_ok() {
                    let v: Vec<f64> = rest
                        .split_whitespace()
                        .filter_map(|w| w.parse().ok())
                        .collect();
                    if v.len() != 4 {
                        return Err(format!("parameter line {t:?}"));
                    }
                    starts[0].push(v[0]);
                    starts[1].push(v[1]);
                    certified.push(v[2]);
                }
            }
        }
        let rss_line = lines
            .iter()
            .find(|l| l.starts_with("Residual Sum of Squares:"))
            .ok_or("no RSS")?;
        let certified_rss = rss_line
            .split_whitespace()
            .last()
            .and_then(|v| v.parse().ok())
            .ok_or("bad RSS")?;
        let data_at = lines
            .iter()
            .rposition(|l| l.starts_with("Data:"))
            .ok_or("no Data: header")?;
        let columns = lines[data_at].split_whitespace().count() - 1;
        let mut data = Vec::new();
        for l in &lines[data_at + 1..] {
            let v: Vec<f64> = l
                .split_whitespace()
                .filter_map(|w| w.parse().ok())
                .collect();
            if v.is_empty() {
                continue;
            }
            if v.len() != columns {
                return Err(format!(
                    "data line {l:?} has {} columns, expected {columns}",
                    v.len()
                ));
            }
            data.push((v[0], v[1..].to_vec()));
        }
        Ok(Self {
            name: name.to_string(),
            model,
            model_text: rhs.to_string(),
            log_response,
            starts,
            certified,
            certified_rss,
            data,
        })
    }

    /// The regression as a least-squares problem: `r_i = y_i − f(x_i; b)`.
    pub fn problem(&self) -> AdProblem {
        let model = self.model.clone();
        let data = self.data.clone();
        let log = self.log_response;
        AdProblem {
            n: self.certified.len(),
            m: self.data.len(),
            f: Box::new(move |b| {
                data.iter()
                    .map(|(y, x)| {
                        let y = if log { y.ln() } else { *y };
                        let f = model.eval(b, x).unwrap_or(Dual::c(f64::NAN));
                        Dual::c(y) - f
                    })
                    .collect()
            }),
        }
    }
}

/// The directory of the NIST files in this repository (`tests/data/nist-strd`).
pub fn nist_dir() -> std::path::PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("data/nist-strd")
}

/// The 19 dataset names, lower then average difficulty.
pub const NIST_SETS: [&str; 19] = [
    "Misra1a", "Chwirut2", "Chwirut1", "Lanczos3", "Gauss1", "Gauss2", "DanWood", "Misra1b",
    "Kirby2", "Hahn1", "Nelson", "MGH17", "Lanczos1", "Lanczos2", "Gauss3", "Misra1c", "Misra1d",
    "Roszman1", "ENSO",
];

/// Log relative error as significant digits: `−log10(|a − b|/|b|)`, capped at 15.
pub fn digits(a: f64, b: f64) -> f64 {
    if a == b {
        return 15.0;
    }
    let rel = ((a - b) / b).abs();
    (-rel.log10()).clamp(0.0, 15.0)
}
