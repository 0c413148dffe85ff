//! The checks every scene passes before particles are generated, whether it came from TOML or
//! from the builder.

use crate::error::SceneError;
use crate::spec::{axes, Method, Point, ProbeSpec, Scene, Shape};

fn finite_point(field: &str, p: &Point) -> Result<(), SceneError> {
    if p.iter().all(|c| c.is_finite()) {
        Ok(())
    } else {
        Err(SceneError::field(
            field,
            format!("{p:?} is not a finite point"),
        ))
    }
}

fn positive(field: &str, value: f64) -> Result<(), SceneError> {
    if value.is_finite() && value > 0.0 {
        Ok(())
    } else {
        Err(SceneError::field(
            field,
            format!("{value} (expected a finite value > 0)"),
        ))
    }
}

fn check_box(field: &str, min: &Point, max: &Point, dimensions: usize) -> Result<(), SceneError> {
    finite_point(&format!("{field}.min"), min)?;
    finite_point(&format!("{field}.max"), max)?;
    for &k in axes(dimensions) {
        if max[k] <= min[k] {
            return Err(SceneError::field(
                format!("{field}.max"),
                format!("{max:?} is not above min {min:?} on axis {k}"),
            ));
        }
    }
    Ok(())
}

fn check_shape(field: &str, shape: &Shape, dimensions: usize) -> Result<(), SceneError> {
    match shape {
        Shape::Cuboid { min, max } => check_box(field, min, max, dimensions),
        Shape::Ball { centre, radius } => {
            finite_point(&format!("{field}.centre"), centre)?;
            positive(&format!("{field}.radius"), *radius)
        }
        Shape::Cylinder {
            base,
            radius,
            height,
        } => {
            finite_point(&format!("{field}.base"), base)?;
            positive(&format!("{field}.radius"), *radius)?;
            positive(&format!("{field}.height"), *height)
        }
    }
}

fn inside(p: &Point, lo: &Point, hi: &Point, tolerance: f64) -> bool {
    (0..3).all(|k| p[k] >= lo[k] - tolerance && p[k] <= hi[k] + tolerance)
}

impl Scene {
    /// Solid layers the scene's method puts under walls: `⌈2h/dp⌉` for SPH's dynamic
    /// boundaries (3 with the default h = 1.5 dp), one wall and two dummy layers (or more when
    /// `r_e > 3 l0`) for MPS.
    pub fn boundary_layers(&self) -> usize {
        match self.method {
            Method::Sph => {
                let h_over_dp = self.sph.h_over_dp.unwrap_or(1.5);
                ((2.0 * h_over_dp) - 1e-6).ceil().max(1.0) as usize
            }
            Method::Mps => {
                let re = self.mps.re_over_l0.unwrap_or(2.1);
                (re - 1e-6).ceil().max(3.0) as usize
            }
        }
    }

    /// The domain: `domain` when given; otherwise the tank (or the fluid and solids) with the
    /// boundary layers and two more spacings around, and half the tank height above the walls
    /// for splashes.
    pub fn domain_bounds(&self) -> (Point, Point) {
        if let Some(d) = &self.domain {
            return (d.min, d.max);
        }
        let (mut lo, mut hi) = match &self.tank {
            Some(t) => (t.min, t.max),
            None => ([f64::INFINITY; 3], [f64::NEG_INFINITY; 3]),
        };
        let shapes = self
            .fluid_blocks
            .iter()
            .map(|b| &b.shape)
            .chain(self.solids.iter().map(|s| &s.shape));
        for shape in shapes {
            let (a, b) = shape.bounds();
            for k in 0..3 {
                lo[k] = lo[k].min(a[k]);
                hi[k] = hi[k].max(b[k]);
            }
        }
        let margin = (self.boundary_layers() as f64 + 2.0) * self.dp;
        let height = hi[2] - lo[2];
        for k in 0..3 {
            lo[k] -= margin;
            hi[k] += margin;
        }
        hi[2] += 0.5 * height;
        (lo, hi)
    }

    /// Checks every field: positive sizes and intervals, well-formed shapes, water and probes
    /// inside the domain (and the tank), probes with unique names that refer to existing
    /// solids. Overlaps of water and solids are found when particles are generated.
    pub fn validate(&self) -> Result<(), SceneError> {
        check_file_name("name", &self.name)?;
        if let Some(dir) = &self.output.dir {
            if dir.trim().is_empty() || dir.chars().any(char::is_control) {
                return Err(SceneError::field(
                    "output.dir",
                    format!("{dir:?} (expected a folder name: not empty, no control characters)"),
                ));
            }
        }
        positive("dp", self.dp)?;
        positive("t_end", self.t_end)?;
        self.check_plane()?;
        if let Some(c) = self.output.checkpoint_interval {
            positive("output.checkpoint_interval", c)?;
        }
        positive("limits.max_particles", self.limits.max_particles)?;
        positive("limits.max_probe_rows", self.limits.max_probe_rows)?;
        positive("limits.max_snapshots", self.limits.max_snapshots)?;
        if let Some(gb) = self.limits.max_memory_gb {
            positive("limits.max_memory_gb", gb)?;
        }
        self.check_ratios()?;
        positive("fluid.rho0", self.fluid.rho0)?;
        if !(self.fluid.nu.is_finite() && self.fluid.nu >= 0.0) {
            return Err(SceneError::field(
                "fluid.nu",
                format!("{} (expected a finite value ≥ 0)", self.fluid.nu),
            ));
        }
        finite_point("fluid.gravity", &self.fluid.gravity)?;
        positive("output.probe_interval", self.output.probe_interval)?;
        if let Some(s) = self.output.snapshot_interval {
            positive("output.snapshot_interval", s)?;
        }
        one_of(
            "sph.diffusion",
            &self.sph.diffusion,
            &["molteni", "fourtakas", "fourtakas_full", "none"],
        )?;
        one_of("sph.boundary", &self.sph.boundary, &["dbc", "mdbc"])?;
        if self.sph.riemann_walls == Some(true) {
            if self.sph.riemann != Some(true) {
                return Err(SceneError::field(
                    "sph.riemann_walls",
                    "true without `riemann = true` (the wall's share of the Riemann term)",
                ));
            }
            if self.sph.boundary.as_deref() == Some("dbc") {
                return Err(SceneError::field(
                    "sph.riemann_walls",
                    "true with `boundary = \"dbc\"` (it acts along the wall normals of mDBC)",
                ));
            }
        }
        one_of(
            "sph.slip",
            &self.sph.slip,
            &["wall", "no_slip", "free_slip"],
        )?;
        one_of(
            "sph.wall_tension",
            &self.sph.wall_tension,
            &["resolved", "everywhere", "nowhere"],
        )?;
        one_of(
            "sph.free_surface_pressure",
            &self.sph.free_surface_pressure,
            &["unbounded", "non_negative"],
        )?;
        one_of(
            "sph.pair_evaluation",
            &self.sph.pair_evaluation,
            &["once", "both_sides"],
        )?;
        one_of(
            "mps.preconditioner",
            &self.mps.preconditioner,
            &["multigrid", "ic0", "jacobi"],
        )?;
        one_of(
            "mps.source",
            &self.mps.source,
            &[
                "number_density",
                "higher_order",
                "error_compensating",
                "mixed",
            ],
        )?;
        one_of(
            "mps.pressure_gradient",
            &self.mps.pressure_gradient,
            &["corrected", "symmetric"],
        )?;
        one_of(
            "mps.surface_pressure",
            &self.mps.surface_pressure,
            &["zero", "half_spacing"],
        )?;
        for (i, probe) in self.probes.iter().enumerate() {
            if let ProbeSpec::Pressure {
                reading: Some(r), ..
            } = probe
            {
                if !matches!(r.as_str(), "shepard" | "surface") {
                    return Err(SceneError::field(
                        format!("probe[{i}].reading"),
                        format!("`{r}` (expected shepard or surface)"),
                    ));
                }
            }
        }
        if let Some(tank) = &self.tank {
            check_box("tank", &tank.min, &tank.max, self.dimensions)?;
        }
        if let Some(d) = &self.domain {
            check_box("domain", &d.min, &d.max, self.dimensions)?;
        }
        if self.fluid_blocks.is_empty() {
            return Err(SceneError::field(
                "fluid_block",
                "a scene needs at least one fluid block",
            ));
        }
        let (lo, hi) = self.domain_bounds();
        let tolerance = 1e-9 * (hi[0] - lo[0]).abs().max(1.0);
        for (i, block) in self.fluid_blocks.iter().enumerate() {
            let field = format!("fluid_block[{i}].shape");
            check_shape(&field, &block.shape, self.dimensions)?;
            let (a, b) = block.shape.bounds();
            if !(inside(&a, &lo, &hi, tolerance) && inside(&b, &lo, &hi, tolerance)) {
                return Err(SceneError::field(
                    field,
                    format!("water from {a:?} to {b:?} lies outside the domain {lo:?} to {hi:?}"),
                ));
            }
            if let Some(tank) = &self.tank {
                if !(inside(&a, &tank.min, &tank.max, tolerance)
                    && inside(&b, &tank.min, &tank.max, tolerance))
                {
                    return Err(SceneError::field(
                        field,
                        format!(
                            "water from {a:?} to {b:?} lies outside the tank {:?} to {:?}",
                            tank.min, tank.max
                        ),
                    ));
                }
            }
        }
        for (i, block) in self.fluid_blocks.iter().enumerate() {
            let thinnest = block.shape.thinnest_side_in(self.dimensions);
            if thinnest < MIN_SPACINGS_ACROSS_WATER * self.dp {
                return Err(SceneError::field(
                    format!("fluid_block[{i}].shape"),
                    format!(
                        "its thinnest side, {thinnest} m, is {:.2} spacings of dp = {} m: water \
                         needs at least {MIN_SPACINGS_ACROSS_WATER} spacings across (use dp ≤ {} m)",
                        thinnest / self.dp,
                        self.dp,
                        thinnest / MIN_SPACINGS_ACROSS_WATER
                    ),
                ));
            }
        }
        for (i, solid) in self.solids.iter().enumerate() {
            let field = format!("solid[{i}]");
            if solid.name.trim().is_empty() || solid.name == "tank" {
                return Err(SceneError::field(
                    format!("{field}.name"),
                    format!(
                        "`{}` (expected a non-empty name other than `tank`)",
                        solid.name
                    ),
                ));
            }
            if self.solids[..i].iter().any(|s| s.name == solid.name) {
                return Err(SceneError::field(
                    format!("{field}.name"),
                    format!("`{}` is used by another solid", solid.name),
                ));
            }
            check_shape(&format!("{field}.shape"), &solid.shape, self.dimensions)?;
            let (a, b) = solid.shape.bounds();
            let overlaps = |lo: &Point, hi: &Point| {
                axes(self.dimensions)
                    .iter()
                    .all(|&k| b[k] > lo[k] && a[k] < hi[k])
            };
            if !overlaps(&lo, &hi) {
                return Err(SceneError::field(
                    format!("{field}.shape"),
                    format!(
                        "the solid from {a:?} to {b:?} lies entirely outside the domain {lo:?} to {hi:?}"
                    ),
                ));
            }
            if let Some(tank) = &self.tank {
                if !overlaps(&tank.min, &tank.max) {
                    return Err(SceneError::field(
                        format!("{field}.shape"),
                        format!(
                            "the solid from {a:?} to {b:?} lies entirely outside the tank {:?} to {:?}: no water can reach it",
                            tank.min, tank.max
                        ),
                    ));
                }
            }
            if let Some(m) = &solid.motion {
                finite_point(&format!("{field}.motion.velocity"), &m.velocity)?;
                if !m.start.is_finite() || m.stop.is_some_and(|s| s.is_nan() || s < m.start) {
                    return Err(SceneError::field(
                        format!("{field}.motion"),
                        format!(
                            "start {} / stop {:?} (expected a finite start before the stop)",
                            m.start, m.stop
                        ),
                    ));
                }
            }
        }
        for (i, probe) in self.probes.iter().enumerate() {
            let field = format!("probe[{i}]");
            let name = probe.name();
            if name.is_empty() || !name.chars().all(|c| c.is_ascii_alphanumeric() || c == '_') {
                return Err(SceneError::field(
                    format!("{field}.name"),
                    format!("`{name}` (expected letters, digits and `_`: it becomes a CSV column)"),
                ));
            }
            if self.probes[..i].iter().any(|p| p.name() == name) {
                return Err(SceneError::field(
                    format!("{field}.name"),
                    format!("`{name}` is used by another probe"),
                ));
            }
            let outside = |p: &Point| {
                SceneError::field(
                    field.clone(),
                    format!("probe `{name}` at {p:?} lies outside the domain {lo:?} to {hi:?}"),
                )
            };
            match probe {
                ProbeSpec::Gauge {
                    x, y, z_min, z_max, ..
                } => {
                    let base = [*x, *y, z_min.unwrap_or(lo[2])];
                    finite_point(&field, &base)?;
                    if !inside(&base, &lo, &hi, tolerance) {
                        return Err(outside(&base));
                    }
                    if let (Some(a), Some(b)) = (z_min, z_max) {
                        if b <= a {
                            return Err(SceneError::field(
                                format!("{field}.z_max"),
                                format!("{b} is not above z_min {a}"),
                            ));
                        }
                    }
                }
                ProbeSpec::Pressure {
                    position,
                    normal,
                    offset,
                    ..
                } => {
                    finite_point(&format!("{field}.position"), position)?;
                    if !inside(position, &lo, &hi, tolerance) {
                        return Err(outside(position));
                    }
                    let norm = normal.iter().map(|c| c * c).sum::<f64>().sqrt();
                    if !(norm.is_finite() && norm > 0.0) {
                        return Err(SceneError::field(
                            format!("{field}.normal"),
                            format!("{normal:?} (expected a non-zero vector into the fluid)"),
                        ));
                    }
                    if let Some(o) = offset {
                        if !(o.is_finite() && *o >= 0.0) {
                            return Err(SceneError::field(
                                format!("{field}.offset"),
                                format!("{o} (expected a finite distance ≥ 0)"),
                            ));
                        }
                    }
                }
                ProbeSpec::Force {
                    solid, component, ..
                } => {
                    if solid == "tank" {
                        if self.tank.is_none() {
                            return Err(SceneError::field(
                                format!("{field}.solid"),
                                "`tank`, but the scene has no tank",
                            ));
                        }
                    } else {
                        match self.solids.iter().find(|s| &s.name == solid) {
                            None => {
                                return Err(SceneError::field(
                                    format!("{field}.solid"),
                                    format!("no solid is named `{solid}`"),
                                ))
                            }
                            Some(s) if !matches!(s.shape, Shape::Cuboid { .. }) => {
                                return Err(SceneError::field(
                                    format!("{field}.solid"),
                                    format!("`{solid}` is not a cuboid: forces are measured on cuboid faces"),
                                ))
                            }
                            Some(_) => {}
                        }
                    }
                    if component.is_some_and(|c| c > 2 || !axes(self.dimensions).contains(&c)) {
                        return Err(SceneError::field(
                            format!("{field}.component"),
                            match self.dimensions {
                                2 => format!(
                                    "{component:?} (expected 0 or 2 for x, z: the scene is 2D)"
                                ),
                                _ => format!("{component:?} (expected 0, 1 or 2 for x, y, z)"),
                            },
                        ));
                    }
                }
                ProbeSpec::Front { .. } => {}
            }
        }
        for (i, c) in self.output.compare.iter().enumerate() {
            if !self.probes.iter().any(|p| p.name() == c.probe) {
                return Err(SceneError::field(
                    format!("output.compare[{i}].probe"),
                    format!("no probe is named `{}`", c.probe),
                ));
            }
        }
        Ok(())
    }
}

/// Water thinner than this many spacings is refused: a block of one particle across has no
/// interior for the kernel sums (`--dp 1` on a 0.55 m column gives one particle).
const MIN_SPACINGS_ACROSS_WATER: f64 = 2.0;
/// Water thinner than this many spacings gets a warning ([`Scene::warnings`]): coarse tests
/// may mean it, validation runs do not.
const FEW_SPACINGS_ACROSS_WATER: f64 = 4.0;

/// A name that becomes a file or folder name: no path separators, no `..`, no control
/// characters, not hidden.
fn check_file_name(field: &str, name: &str) -> Result<(), SceneError> {
    let bad = name.trim().is_empty()
        || name.starts_with('.')
        || name.len() > 100
        || name
            .chars()
            .any(|c| c.is_control() || matches!(c, '/' | '\\' | ':'));
    if bad {
        return Err(SceneError::field(
            field,
            format!(
                "{name:?} (expected a plain file name of at most 100 characters: no `/`, `\\`, \
                 `:` or control characters, not starting with `.`)"
            ),
        ));
    }
    Ok(())
}

/// `value`, when set, within `[low, high]`, with why in the message.
fn within(
    field: &str,
    value: Option<f64>,
    low: f64,
    high: f64,
    why: &str,
) -> Result<(), SceneError> {
    match value {
        Some(v) if !(v.is_finite() && v >= low && v <= high) => Err(SceneError::field(
            field,
            format!("{v} (expected {low} to {high}: {why})"),
        )),
        _ => Ok(()),
    }
}

impl Scene {
    /// What a valid scene may mean but probably does not: water fewer than 4 spacings across
    /// its thinnest side. `meshfree run` prints them and `summary.json` keeps them.
    pub fn warnings(&self) -> Vec<String> {
        let mut warnings = Vec::new();
        for (i, block) in self.fluid_blocks.iter().enumerate() {
            let thinnest = block.shape.thinnest_side_in(self.dimensions);
            if thinnest < FEW_SPACINGS_ACROSS_WATER * self.dp {
                warnings.push(format!(
                    "fluid_block[{i}].shape: its thinnest side, {thinnest} m, is only {:.2} \
                     spacings of dp = {} m (fewer than {FEW_SPACINGS_ACROSS_WATER}): expect \
                     answers far from converged",
                    thinnest / self.dp,
                    self.dp
                ));
            }
        }
        warnings
    }

    /// The method settings that are ratios or coefficients, each within its physical range.
    fn check_ratios(&self) -> Result<(), SceneError> {
        let s = &self.sph;
        within(
            "sph.h_over_dp",
            s.h_over_dp,
            1.0,
            4.0,
            "a support 2h of 2 to 8 spacings",
        )?;
        within(
            "sph.coef_sound",
            s.coef_sound,
            1.0,
            200.0,
            "c0 = coef_sound √(gH); 10–40 keeps density errors near 1 %",
        )?;
        within(
            "sph.cfl",
            s.cfl,
            1e-3,
            1.0,
            "the Courant number of the time step",
        )?;
        within(
            "sph.alpha",
            s.alpha,
            0.0,
            1.0,
            "artificial viscosity, 0.01 in the reference paper",
        )?;
        within(
            "sph.delta",
            s.delta,
            0.0,
            1.0,
            "density diffusion, 0.1 in the reference paper",
        )?;
        within(
            "sph.riemann_eta",
            s.riemann_eta,
            0.0,
            100.0,
            "the slope of the Riemann limiter, 3 in Zhang et al. 2017",
        )?;
        if let Some(h) = s.reference_height {
            positive("sph.reference_height", h)?;
        }
        let m = &self.mps;
        within(
            "mps.re_over_l0",
            m.re_over_l0,
            1.5,
            5.0,
            "an effective radius of 1.5 to 5 spacings",
        )?;
        within(
            "mps.cfl",
            m.cfl,
            1e-3,
            1.0,
            "the Courant number of the time step",
        )?;
        within(
            "mps.relaxation",
            m.relaxation,
            0.0,
            1.0,
            "the relaxation γ of the source term",
        )?;
        within(
            "mps.compressibility",
            m.compressibility,
            0.0,
            1e-3,
            "the artificial compressibility α_c, 1e-8 by default",
        )?;
        within(
            "mps.tolerance",
            m.tolerance,
            1e-15,
            0.1,
            "the relative residual of the pressure solve",
        )?;
        if let Some(dt) = m.max_dt {
            positive("mps.max_dt", dt)?;
        }
        if self.method == Method::Sph {
            let g = self.fluid.gravity.iter().map(|c| c * c).sum::<f64>().sqrt();
            if !(g.is_finite() && g > 0.0) {
                return Err(SceneError::field(
                    "fluid.gravity",
                    format!(
                        "{:?}: SPH needs gravity, its sound speed is c0 = coef_sound √(|g| H)",
                        self.fluid.gravity
                    ),
                ));
            }
        }
        Ok(())
    }
}

/// A string setting that must be one of `choices` (when given): the error names the field, the
/// value and the choices.
fn one_of(field: &str, value: &Option<String>, choices: &[&str]) -> Result<(), SceneError> {
    match value {
        Some(v) if !choices.contains(&v.as_str()) => {
            let expected = match choices {
                [] => String::new(),
                [only] => (*only).to_string(),
                [rest @ .., last] => format!("{} or {last}", rest.join(", ")),
            };
            Err(SceneError::field(
                field,
                format!("`{v}` (expected {expected})"),
            ))
        }
        _ => Ok(()),
    }
}
