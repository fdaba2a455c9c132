//! The moments scenario file: its object (`shape`), views, normals and
//! control settings, validated, and the object it describes ([`Body`]).

use nalgebra::Isometry3;
use serde::{Deserialize, Serialize};
use sonoservo_control::moments::MomentServoOptions;
use sonoservo_geometry::Egg;
use sonoservo_geometry::shape::{HARMONIC_TERMS, Harmonic, Mesh, Shape, Superellipsoid, Surface};

use crate::SimError;
use crate::scenario::spec::{PoseSpec, Units};

/// The object of a moments scenario, lengths in the file's unit.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(tag = "kind", rename_all = "snake_case", deny_unknown_fields)]
pub enum ShapeSpec {
    /// The paper's egg.
    Egg {
        /// Half-length along the axis.
        a: f64,
        /// Half-width along oy.
        b: f64,
        /// Half-width along oz.
        c: f64,
        /// Asymmetry.
        d: f64,
    },
    /// A sphere deformed by spherical harmonics of degrees 1–3.
    Harmonic {
        /// Mean radius.
        radius: f64,
        /// Up to 15 coefficients (dimensionless).
        coefficients: Vec<f64>,
    },
    /// Barr's superellipsoid.
    Superellipsoid {
        /// Half-axis along x.
        a: f64,
        /// Half-axis along y.
        b: f64,
        /// Half-axis along z.
        c: f64,
        /// Exponent between the z axis and the xy plane.
        e1: f64,
        /// Exponent within the xy plane.
        e2: f64,
    },
    /// A closed triangle mesh: a Wavefront OBJ or an STL file (binary or
    /// ASCII, by its `.obj` or `.stl` extension; relative to the
    /// scenario's folder; vertices in the file's length unit), or
    /// `"built-in lesion"`.
    Mesh {
        /// The file (`obj` is accepted for it too).
        #[serde(alias = "obj")]
        file: String,
    },
}

/// Where the servo's surface normals come from.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum NormalsSource {
    /// The object's (the method's best case).
    #[default]
    Exact,
    /// Estimated on line (`sonoservo_estimation::normals`): the desired
    /// view recorded with a 1.5 mm sweep through it, and the same sweep
    /// made at the start before the servo runs. The contour is traced by
    /// rays, on a mesh too.
    Estimated,
}

/// The control settings of a moments scenario.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct MomentsControl {
    /// The control period, s.
    pub period: f64,
    /// Steps.
    pub iterations: usize,
    /// Rays tracing the section (implicit shapes, and a mesh's section
    /// when its normals are estimated).
    pub rays: usize,
    /// The servo's options (defaults: the safe ones of
    /// [`MomentServoOptions::default`]).
    pub servo: MomentServoOptions,
}

impl Default for MomentsControl {
    fn default() -> Self {
        Self {
            period: 0.04,
            iterations: 750,
            rays: 60,
            servo: MomentServoOptions::default(),
        }
    }
}

/// The marker `method = "moments"`.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Method {
    /// The moments method.
    Moments,
}

/// A moments scenario as its file states it.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct MomentsScenario {
    /// Short name (folder of its outputs).
    pub name: String,
    /// Title for the report.
    #[serde(default)]
    pub title: String,
    /// Always `"moments"`.
    pub method: Method,
    /// The file's units.
    pub units: Units,
    /// The object.
    pub shape: ShapeSpec,
    /// The desired view: the object in the desired probe frame, `sMo*`.
    pub desired: PoseSpec,
    /// The desired probe pose in the start's frame.
    pub displacement: PoseSpec,
    /// Where the normals come from.
    #[serde(default)]
    pub normals: NormalsSource,
    /// The control settings.
    #[serde(default)]
    pub control: MomentsControl,
    /// Arrival tolerance `[translation, rotation]` in the file's units
    /// (default 0.05 cm and 0.5°).
    #[serde(default)]
    pub arrival: Option<[f64; 2]>,
}

/// The object a run cuts.
#[derive(Debug, Clone)]
pub enum Body {
    /// An implicit shape, traced by rays.
    Shape(Shape),
    /// A mesh, cut exactly.
    Mesh(Mesh),
}

impl Body {
    /// Whether `p` (object frame, m) is inside.
    pub fn contains(&self, p: &nalgebra::Point3<f64>) -> bool {
        match self {
            Body::Shape(shape) => shape.contains(p),
            Body::Mesh(mesh) => mesh.contains(p),
        }
    }

    /// The radius of a ball about the object frame's origin that holds it.
    pub fn bounding_radius(&self) -> f64 {
        match self {
            Body::Shape(shape) => shape.bounding_radius(),
            Body::Mesh(mesh) => mesh.bounding_radius(),
        }
    }
}

/// The built-in lesion mesh (`tools/mesh/make_lesion.py`, metres).
pub const BUILTIN_LESION: &str = include_str!("../../data/lesion.obj");

impl MomentsScenario {
    /// The desired view `sMo*`, in metres and radians.
    pub fn desired_view(&self) -> Isometry3<f64> {
        self.desired.to_isometry(&self.units)
    }

    /// Reads a moments scenario file: an error if it is not one (an egg
    /// scenario, say) or is invalid.
    pub fn load(path: &std::path::Path) -> Result<Self, SimError> {
        let origin = path.display().to_string();
        let text = std::fs::read_to_string(path).map_err(|e| SimError::Io {
            path: origin.clone(),
            message: e.to_string(),
        })?;
        if !Self::is_moments(&text) {
            return Err(SimError::Scenario {
                file: origin,
                message: "not a moments scenario (method = \"moments\")".into(),
            });
        }
        Self::from_toml(&origin, &text)
    }

    /// Whether TOML text is a moments scenario (`method = "moments"`).
    pub fn is_moments(text: &str) -> bool {
        toml::from_str::<toml::Table>(text)
            .ok()
            .and_then(|t| {
                t.get("method")
                    .and_then(|m| m.as_str())
                    .map(|m| m == "moments")
            })
            .unwrap_or(false)
    }

    /// Parses and validates TOML text; `origin` names it in errors.
    pub fn from_toml(origin: &str, text: &str) -> Result<Self, SimError> {
        let bad = |message: String| SimError::Scenario {
            file: origin.to_string(),
            message,
        };
        let mut s: Self =
            toml::from_str(text).map_err(|e| bad(crate::scenario::one_line(&e, text)))?;
        if s.title.is_empty() {
            s.title = s.name.clone();
        }
        let c = &s.control;
        if !(c.period > 0.0 && c.period.is_finite()) || c.iterations == 0 || c.rays < 9 {
            return Err(bad(
                "control: period must be positive, iterations at least 1, rays at least 9".into(),
            ));
        }
        c.servo
            .validate()
            .map_err(|e| bad(format!("control.servo: {e}")))?;
        if let Some([t, r]) = s.arrival
            && !(t > 0.0 && r > 0.0 && t.is_finite() && r.is_finite())
        {
            return Err(bad("arrival: both tolerances must be positive".into()));
        }
        Ok(s)
    }

    /// The object, in metres; `folder` is where a mesh's OBJ path is
    /// relative to.
    pub fn object(&self, folder: Option<&std::path::Path>) -> Result<Body, SimError> {
        let k = self.units.length.metres();
        let geo = |e: sonoservo_geometry::GeometryError| {
            SimError::Invalid(format!("{}: shape: {e}", self.name))
        };
        Ok(match &self.shape {
            ShapeSpec::Egg { a, b, c, d } => Body::Shape(Shape::Egg(
                Egg::new(a * k, b * k, c * k, d * k).map_err(geo)?,
            )),
            ShapeSpec::Harmonic {
                radius,
                coefficients,
            } => {
                if coefficients.len() > HARMONIC_TERMS {
                    return Err(SimError::Invalid(format!(
                        "{}: shape: at most {HARMONIC_TERMS} harmonic coefficients",
                        self.name
                    )));
                }
                let mut c = [0.0; HARMONIC_TERMS];
                c[..coefficients.len()].copy_from_slice(coefficients);
                Body::Shape(Shape::Harmonic(Harmonic::new(radius * k, c).map_err(geo)?))
            }
            ShapeSpec::Superellipsoid { a, b, c, e1, e2 } => Body::Shape(Shape::Superellipsoid(
                Superellipsoid::new(a * k, b * k, c * k, *e1, *e2).map_err(geo)?,
            )),
            ShapeSpec::Mesh { file } => {
                if file == "built-in lesion" {
                    // The built-in mesh is in metres.
                    return Ok(Body::Mesh(Mesh::from_obj(BUILTIN_LESION).map_err(geo)?));
                }
                let path = folder.map_or_else(|| file.into(), |f| f.join(file));
                let read = |e: std::io::Error| {
                    SimError::Invalid(format!("{}: {}: {e}", self.name, path.display()))
                };
                let extension = path
                    .extension()
                    .and_then(|e| e.to_str())
                    .map(str::to_ascii_lowercase);
                let mesh = match extension.as_deref() {
                    Some("stl") => Mesh::from_stl(&std::fs::read(&path).map_err(read)?),
                    Some("obj") => Mesh::from_obj(&std::fs::read_to_string(&path).map_err(read)?),
                    _ => {
                        return Err(SimError::Invalid(format!(
                            "{}: {}: a mesh file must be .obj or .stl",
                            self.name,
                            path.display()
                        )));
                    }
                }
                .map_err(|e| {
                    SimError::Invalid(format!("{}: {}: {e}", self.name, path.display()))
                })?;
                let (v, t) = mesh.parts();
                let scaled = v.iter().map(|p| p * k).collect();
                Body::Mesh(Mesh::new(scaled, t.to_vec()).map_err(geo)?)
            }
        })
    }
}
