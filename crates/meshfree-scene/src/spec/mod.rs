//! What a scene declares, as plain data: built in Rust (see [`SceneBuilder`]) or read from TOML
//! (see [`Scene::from_toml`]), with one validation for both.

use crate::error::SceneError;
use crate::estimate::Limits;
use serde::{Deserialize, Deserializer, Serialize};

mod geometry;
mod probe;

pub use geometry::{Domain, FluidBlock, LinearMotionSpec, Placement, Shape, Solid, Tank};
pub use probe::{Face, ProbeSpec};

/// A point or vector in metres.
pub type Point = [f64; 3];

/// The axes of [`Point`]s a scene of `dimensions` runs along: x, y, z in 3D; x, z in 2D (a
/// 2D scene lies in the x–z plane).
pub(crate) fn axes(dimensions: usize) -> &'static [usize] {
    if dimensions == 2 {
        &[0, 2]
    } else {
        &[0, 1, 2]
    }
}

/// Reads a [`Point`] from exactly three numbers: a list of two or four is an error naming the
/// count, never a point with a coordinate dropped or missing.
fn point<'de, D: Deserializer<'de>>(deserializer: D) -> Result<Point, D::Error> {
    let values = Vec::<f64>::deserialize(deserializer)?;
    <Point>::try_from(values.as_slice()).map_err(|_| {
        serde::de::Error::custom(format!(
            "expected a point of 3 numbers [x, y, z], found {} ({values:?})",
            values.len()
        ))
    })
}

/// The particle method a scene runs with.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Method {
    /// Weakly-compressible SPH (`meshfree-sph`).
    Sph,
    /// MPS with its pressure Poisson equation (`meshfree-mps`).
    Mps,
}

impl std::str::FromStr for Method {
    type Err = SceneError;
    fn from_str(s: &str) -> Result<Self, SceneError> {
        match s {
            "sph" => Ok(Self::Sph),
            "mps" => Ok(Self::Mps),
            _ => Err(SceneError::field(
                "method",
                format!("`{s}` (expected sph or mps)"),
            )),
        }
    }
}

impl Method {
    /// `"sph"` or `"mps"`.
    pub fn name(self) -> &'static str {
        match self {
            Self::Sph => "sph",
            Self::Mps => "mps",
        }
    }
}

/// What the solvers' run-time guards do when they trip (density runaway, a particle through a
/// wall…): end the run with the error, or record a warning in the summary and go on.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Guards {
    /// End the run (default).
    #[default]
    Stop,
    /// Warn and go on.
    Warn,
}

impl std::str::FromStr for Guards {
    type Err = SceneError;
    fn from_str(s: &str) -> Result<Self, SceneError> {
        match s {
            "stop" => Ok(Self::Stop),
            "warn" => Ok(Self::Warn),
            _ => Err(SceneError::field(
                "guards",
                format!("`{s}` (expected stop or warn)"),
            )),
        }
    }
}

fn three() -> usize {
    3
}

fn is_three(value: &usize) -> bool {
    *value == 3
}

fn is_default<T: Default + PartialEq>(value: &T) -> bool {
    *value == T::default()
}

/// A scene: domain, fluid, solids, method, probes and outputs. Unknown TOML keys are errors.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Scene {
    /// Name of the scene (used for the default output folder).
    pub name: String,
    /// The method to run.
    pub method: Method,
    /// Particle spacing `dp` (SPH) or `l0` (MPS), m.
    pub dp: f64,
    /// Simulated time, s.
    pub t_end: f64,
    /// 3 (default) or 2. A 2D scene lies in the x–z plane, z up, as DualSPHysics' 2D cases do:
    /// its points keep the `[x, y, z]` form with `y = 0` (any other `y` is an error), its
    /// shapes are cuboids (rectangles) and balls (discs), and it runs the 2D solvers, whose
    /// particle coordinates are `(x, z)`.
    #[serde(default = "three", skip_serializing_if = "is_three")]
    pub dimensions: usize,
    /// What tripped run-time guards do (default: stop).
    #[serde(default, skip_serializing_if = "is_default")]
    pub guards: Guards,
    /// Fluid properties and gravity.
    #[serde(default)]
    pub fluid: FluidProperties,
    /// SPH settings (used when `method = "sph"`); unset fields keep the library defaults.
    #[serde(default)]
    pub sph: SphSettings,
    /// MPS settings (used when `method = "mps"`); unset fields keep the library defaults.
    #[serde(default)]
    pub mps: MpsSettings,
    /// Domain bounds; by default the tank and solids with their boundary layers, with half the
    /// tank height above its walls for splashes.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub domain: Option<Domain>,
    /// The tank (an inner box, its walls generated outside it).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub tank: Option<Tank>,
    /// Water at rest at t = 0 (`[[fluid_block]]` tables).
    #[serde(default, rename = "fluid_block")]
    pub fluid_blocks: Vec<FluidBlock>,
    /// Rigid solids: obstacles, gates (`[[solid]]` tables).
    #[serde(default, rename = "solid", skip_serializing_if = "Vec::is_empty")]
    pub solids: Vec<Solid>,
    /// Probes (`[[probe]]` tables); only those declared are computed.
    #[serde(default, rename = "probe", skip_serializing_if = "Vec::is_empty")]
    pub probes: Vec<ProbeSpec>,
    /// Outputs.
    #[serde(default)]
    pub output: OutputSettings,
    /// What a run may use before it is refused (particles, memory, rows, snapshots).
    #[serde(default, skip_serializing_if = "is_default")]
    pub limits: Limits,
}

/// Fluid properties.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct FluidProperties {
    /// Reference density ρ0, kg/m³.
    pub rho0: f64,
    /// Kinematic viscosity ν, m²/s (MPS; SPH uses its artificial viscosity unless `laminar`).
    pub nu: f64,
    /// Gravity, m/s².
    #[serde(deserialize_with = "point")]
    pub gravity: Point,
}

impl Default for FluidProperties {
    fn default() -> Self {
        Self {
            rho0: 1000.0,
            nu: 1e-6,
            gravity: [0.0, 0.0, -9.81],
        }
    }
}

/// SPH settings; `None` keeps the default of [`meshfree_sph::SphParameters::new`].
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
#[non_exhaustive]
pub struct SphSettings {
    /// Artificial viscosity α of Eq. (4) (default 0.01).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub alpha: Option<f64>,
    /// Use laminar viscosity with the fluid's ν instead of Eq. (4).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub laminar: Option<bool>,
    /// `h / dp` (default 1.5: support 2h = 3 dp, Table 1).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub h_over_dp: Option<f64>,
    /// `c0 = coef_sound · √(g H)` (default 20).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub coef_sound: Option<f64>,
    /// Water height `H` of the sound speed, m (default: the highest fluid block top above the
    /// tank floor).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub reference_height: Option<f64>,
    /// CFL number (default 0.2).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub cfl: Option<f64>,
    /// Density diffusion: `"molteni"` (Eq. (6), default), `"fourtakas"`, `"fourtakas_full"`
    /// (also for fluid next to solids), `"none"`.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub diffusion: Option<String>,
    /// Density-diffusion coefficient δ (default 0.1).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub delta: Option<f64>,
    /// Remove particles that leave the domain instead of stopping (default true).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub remove_escaped: Option<bool>,
    /// Solid boundary: `"dbc"` (dynamic boundary conditions, Crespo et al. 2007) or `"mdbc"`
    /// (modified DBC with ghost nodes, English et al. 2022). Default: see
    /// [`DEFAULT_SPH_BOUNDARY`].
    #[serde(skip_serializing_if = "Option::is_none")]
    pub boundary: Option<String>,
    /// mDBC's velocity condition: `"wall"` (the wall's velocity, default), `"no_slip"` or
    /// `"free_slip"`.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub slip: Option<String>,
    /// mDBC: where walls may pull fluid (a negative `p_a + p_b`): `"resolved"` (only where
    /// the ghost node's first-order correction is regular, default), `"everywhere"` (English
    /// et al.'s pair law) or `"nowhere"`.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub wall_tension: Option<String>,
    /// The pressure of fluid particles at a free surface: `"unbounded"` (the equation of
    /// state's, default) or `"non_negative"` (`max(p, 0)` where `∇·r < D − 1/2`;
    /// `meshfree_sph::FreeSurfacePressure`).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub free_surface_pressure: Option<String>,
    /// Fluid–fluid pairs: `"once"` (each pair once, default) or `"both_sides"` (every pair from
    /// both particles; the same answers to rounding, slower).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub pair_evaluation: Option<String>,
    /// mDBC: correct before every interaction (default true) or once per step (false, as
    /// DualSPHysics).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub mdbc_every_stage: Option<bool>,
    /// The Riemann dissipation of the pressure term between fluid particles (Zhang et al. 2017,
    /// `meshfree_sph::PressureDissipation`; default false).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub riemann: Option<bool>,
    /// The Riemann limiter's slope η (default 3).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub riemann_eta: Option<f64>,
    /// The Riemann dissipation also between fluid and wall particles, along the wall's normal
    /// (needs `riemann = true` and the mDBC boundary; default false).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub riemann_walls: Option<bool>,
}

impl SphSettings {
    /// Back to the reference paper's pair law: Eq. (3) without the Riemann term and the
    /// library's density diffusion (Eq. (6)), whatever a case chose (e.g.
    /// [`cases::kleefsman`](crate::cases::kleefsman)); the other settings stay.
    pub fn use_paper_pair_law(&mut self) {
        self.riemann = None;
        self.riemann_eta = None;
        self.riemann_walls = None;
        self.diffusion = None;
    }
}

/// The SPH boundary of a scene that does not name one: mDBC, which measures better than DBC on
/// the Kleefsman case at dp 0.05 and 0.04 (docs/validation-history.md, "Case 1 with mDBC").
pub const DEFAULT_SPH_BOUNDARY: &str = "mdbc";

/// MPS settings; `None` keeps the default of [`meshfree_mps::MpsParameters::new`].
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
#[non_exhaustive]
pub struct MpsSettings {
    /// `r_e / l0` (default 2.1, Table 1).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub re_over_l0: Option<f64>,
    /// Courant number of the time step (default 0.2).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub cfl: Option<f64>,
    /// Largest time step, s.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub max_dt: Option<f64>,
    /// Artificial compressibility α_c of the PPE (default 1e-8).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub compressibility: Option<f64>,
    /// Relaxation γ of the PPE source (default 0.01).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub relaxation: Option<f64>,
    /// The collision model (default on).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub collision: Option<bool>,
    /// The collision model acts on the walls' geometric surface too (default on; see
    /// `meshfree_mps::MpsSolver::with_wall_surface`). Off: wall particles only, as the
    /// reference paper.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub wall_surface_collision: Option<bool>,
    /// PPE relative tolerance (default 1e-8).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub tolerance: Option<f64>,
    /// PPE source term: `"number_density"` (Eq. (13), default), `"higher_order"` (Khayyer &
    /// Gotoh 2009), `"error_compensating"` (2011) or `"mixed"` (Tanaka & Masunaga 2010: the
    /// higher-order source plus Eq. (13) with `relaxation`).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub source: Option<String>,
    /// Pressure gradient: `"corrected"` (Eq. (14), default) or `"symmetric"` (CMPS, Khayyer &
    /// Gotoh 2008).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub pressure_gradient: Option<String>,
    /// Free-surface condition: `"half_spacing"` (the hydrostatic pressure of the half spacing of
    /// water above the surface particles, default) or `"zero"` (P = 0 on them, the reference
    /// paper).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub surface_pressure: Option<String>,
    /// PPE preconditioner: `"multigrid"` (smoothed aggregation, default), `"ic0"` (IC(0) in 2
    /// blocks) or `"jacobi"`.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub preconditioner: Option<String>,
}

/// A probe series to compare with measured data in a PNG plot.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Comparison {
    /// The probe's name.
    pub probe: String,
    /// CSV file with a `time_s` column. A relative path is relative to the scene file's folder
    /// when the scene is read with [`Scene::from_file`] (which stores it resolved), and to the
    /// working directory otherwise.
    pub file: String,
    /// The data column.
    pub column: String,
}

/// What a run writes.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
#[non_exhaustive]
pub struct OutputSettings {
    /// Output folder (default `out/<scene name>`).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub dir: Option<String>,
    /// Probe sampling interval, s (1 ms, like the experiment): rows at exactly
    /// `k · probe_interval`, interpolated linearly between the steps around each.
    pub probe_interval: f64,
    /// VTU snapshot interval, s (none when absent).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub snapshot_interval: Option<f64>,
    /// Plots of probes against data (`[[output.compare]]`).
    #[serde(skip_serializing_if = "Vec::is_empty")]
    pub compare: Vec<Comparison>,
    /// Checkpoint interval, simulated s (none when absent): the whole state is saved to
    /// `checkpoint.state` so that `meshfree resume DIR` can go on from it.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub checkpoint_interval: Option<f64>,
}

impl Default for OutputSettings {
    fn default() -> Self {
        Self {
            dir: None,
            probe_interval: 1e-3,
            snapshot_interval: None,
            compare: Vec::new(),
            checkpoint_interval: None,
        }
    }
}

impl Scene {
    /// Reads a scene from TOML text and validates it.
    pub fn from_toml(text: &str) -> Result<Self, SceneError> {
        let scene = Self::parse_toml(text)?;
        scene.validate()?;
        Ok(scene)
    }

    /// Parses a TOML scene without checking its values ([`Scene::validate`] does), for a
    /// caller that changes some before the scene is checked as it will run (the `meshfree`
    /// command's flags).
    pub fn parse_toml(text: &str) -> Result<Self, SceneError> {
        toml::from_str(text).map_err(|e| SceneError::Toml {
            message: e.to_string(),
        })
    }

    /// Reads and validates a TOML scene file.
    pub fn from_file(path: impl AsRef<std::path::Path>) -> Result<Self, SceneError> {
        let scene = Self::parse_file(path)?;
        scene.validate()?;
        Ok(scene)
    }

    /// Reads a TOML scene file without checking its values (see [`Scene::parse_toml`]);
    /// comparison files are resolved against the file's folder as [`Scene::from_file`] does.
    pub fn parse_file(path: impl AsRef<std::path::Path>) -> Result<Self, SceneError> {
        let path = path.as_ref();
        let text = std::fs::read_to_string(path).map_err(|e| SceneError::Io {
            path: path.display().to_string(),
            message: e.to_string(),
        })?;
        let mut scene = Self::parse_toml(&text).map_err(|e| match e {
            SceneError::Toml { message } => SceneError::Toml {
                message: format!("{}: {message}", path.display()),
            },
            e => e,
        })?;
        let folder = path.parent().unwrap_or(std::path::Path::new("."));
        let folder = std::fs::canonicalize(folder).unwrap_or_else(|_| folder.to_path_buf());
        for c in &mut scene.output.compare {
            if std::path::Path::new(&c.file).is_relative() {
                let resolved = folder.join(&c.file);
                c.file = std::fs::canonicalize(&resolved)
                    .unwrap_or(resolved)
                    .display()
                    .to_string();
            }
        }
        Ok(scene)
    }

    /// The scene as TOML text (what [`from_toml`](Self::from_toml) reads back).
    pub fn to_toml(&self) -> Result<String, SceneError> {
        toml::to_string(self).map_err(|e| SceneError::Toml {
            message: e.to_string(),
        })
    }

    /// Starts a scene in Rust; [`SceneBuilder::build`] validates it.
    pub fn builder(name: &str, method: Method, dp: f64, t_end: f64) -> SceneBuilder {
        SceneBuilder {
            scene: Scene {
                name: name.to_string(),
                method,
                dp,
                t_end,
                dimensions: 3,
                guards: Guards::Stop,
                fluid: FluidProperties::default(),
                sph: SphSettings::default(),
                mps: MpsSettings::default(),
                domain: None,
                tank: None,
                fluid_blocks: Vec::new(),
                solids: Vec::new(),
                probes: Vec::new(),
                output: OutputSettings::default(),
                limits: Limits::default(),
            },
        }
    }

    /// The output folder.
    pub fn output_dir(&self) -> std::path::PathBuf {
        match &self.output.dir {
            Some(dir) => dir.into(),
            None => std::path::Path::new("out").join(&self.name),
        }
    }
}

/// Builds a [`Scene`] in Rust, with the validation of TOML scenes.
///
/// ```
/// use meshfree_scene::{Method, ProbeSpec, Scene, Shape};
///
/// let scene = Scene::builder("tank", Method::Sph, 0.02, 0.5)
///     .tank([0.0; 3], [0.3, 0.2, 0.4])
///     .fluid_block(Shape::cuboid([0.0; 3], [0.3, 0.2, 0.2]))
///     .probe(ProbeSpec::Gauge { name: "H".into(), x: 0.15, y: 0.1, z_min: None, z_max: None })
///     .build()
///     .unwrap();
/// assert_eq!(scene.probes[0].column(), "H_m");
/// ```
#[derive(Clone, Debug)]
pub struct SceneBuilder {
    scene: Scene,
}

impl SceneBuilder {
    /// A 2D scene (`dimensions = 2`): the x–z plane, every point with `y = 0`.
    pub fn two_dimensional(mut self) -> Self {
        self.scene.dimensions = 2;
        self
    }

    /// An open tank with inner corners `min`, `max`.
    pub fn tank(mut self, min: Point, max: Point) -> Self {
        self.scene.tank = Some(Tank {
            min,
            max,
            open_top: true,
            placement: Placement::default(),
        });
        self
    }

    /// Explicit domain bounds.
    pub fn domain(mut self, min: Point, max: Point) -> Self {
        self.scene.domain = Some(Domain { min, max });
        self
    }

    /// Water filling `shape` at t = 0.
    pub fn fluid_block(mut self, shape: Shape) -> Self {
        self.scene.fluid_blocks.push(FluidBlock {
            shape,
            placement: Placement::default(),
        });
        self
    }

    /// A fixed solid.
    pub fn solid(mut self, name: &str, shape: Shape) -> Self {
        self.scene.solids.push(Solid {
            name: name.into(),
            shape,
            motion: None,
        });
        self
    }

    /// A solid with an imposed linear motion.
    pub fn moving_solid(mut self, name: &str, shape: Shape, motion: LinearMotionSpec) -> Self {
        self.scene.solids.push(Solid {
            name: name.into(),
            shape,
            motion: Some(motion),
        });
        self
    }

    /// A probe.
    pub fn probe(mut self, probe: ProbeSpec) -> Self {
        self.scene.probes.push(probe);
        self
    }

    /// Changes the scene directly (settings, fluid, outputs).
    pub fn with(mut self, change: impl FnOnce(&mut Scene)) -> Self {
        change(&mut self.scene);
        self
    }

    /// Validates and returns the scene.
    pub fn build(self) -> Result<Scene, SceneError> {
        self.scene.validate()?;
        Ok(self.scene)
    }
}
