//! Stability sweep (issue 7): a small 2D dam break (Koshizuka & Oka, 1 m × 2 m column) and a
//! 2D hydrostatic tank (0.5 m × 0.5 m of water), run across one parameter at a time around the
//! defaults, for both methods. For each point it records whether the run stayed stable, how
//! and when instability showed, the accuracy and the wall time; writes `DIR/sweep.csv`, prints
//! Markdown tables and draws the stability map `DIR/stability_map.png`.
//!
//! Stable means: the run reached its end time without an error (no non-finite value, no
//! particle through a wall, no density / number-density runaway, no collapsed time step, no
//! failed pressure solve: the solvers' guards), and the tank's fluid kinetic energy at the end
//! stays below 1 % of its potential energy scale `ρ g H² W / 2` (a tank that sloshes or boils
//! is not at rest).
//!
//! ```text
//! cargo run --release --features scene --example stability_sweep -- [--out docs/stability] [--quick] [--mps]
//! ```

use meshfree::cases::DamBreak2d;
use meshfree::core::{BoundaryModel, ParticleKind, ParticleSet, Solver, SphKernel, Vector};
use meshfree::kernels::{CubicSpline, WendlandC2};
use meshfree::measure::fluid_front;
use meshfree::mps::{
    FreeSurface, MpsParameters, MpsSolver, PressureGradient, SourceTerm, TimeStep, WallAndDummy,
};
use meshfree::neighbours::CellList;
use meshfree::probes::{nearest_pressure, shepard_pressure};
use meshfree::sph::{DensityDiffusion, DynamicBoundary, SphParameters, SphSolver, Viscosity};
use plotters::prelude::*;
use std::io::Write;
use std::path::PathBuf;
use std::time::Instant;

const G: f64 = 9.81;
const TANK: f64 = 0.5;
const DAM_END: f64 = 0.5;
const TANK_END: f64 = 1.0;

/// One parameter change from the defaults.
#[derive(Clone, Debug)]
struct Point {
    method: &'static str,
    parameter: &'static str,
    value: String,
    sph: SphChange,
    mps: MpsChange,
}

#[derive(Clone, Copy, Debug, Default)]
struct SphChange {
    cfl: Option<f64>,
    alpha: Option<f64>,
    coef_sound: Option<f64>,
    delta: Option<f64>,
    dp: Option<f64>,
    cubic: bool,
}

#[derive(Clone, Copy, Debug, Default)]
struct MpsChange {
    cfl: Option<f64>,
    compressibility: Option<f64>,
    relaxation: Option<f64>,
    re: Option<f64>,
    surface: Option<FreeSurface>,
    no_collision: bool,
    tolerance: Option<f64>,
    source: Option<SourceTerm>,
    gradient: Option<PressureGradient>,
}

/// What one run of one case gave.
#[derive(Clone, Debug, Default)]
struct Outcome {
    /// `None` when it completed; otherwise the error.
    failure: Option<String>,
    /// Time reached (s).
    time: f64,
    /// Dam break: mean |front − data| (m). Tank: |p_bottom / ρ g d − 1|.
    error: f64,
    /// Tank: final kinetic energy over ρ g H² W / 2.
    energy: f64,
    wall: f64,
    particles: usize,
    steps: u64,
}

fn front_data() -> Vec<(f64, f64)> {
    let text = std::fs::read_to_string("data/koshizuka_oka_1996_front.csv")
        .expect("data/koshizuka_oka_1996_front.csv (run from the repository root)");
    text.lines()
        .skip(1)
        .filter_map(|l| {
            let mut it = l.split(',').map(|v| v.trim().parse::<f64>());
            Some((it.next()?.ok()?, it.next()?.ok()?))
        })
        .collect()
}

fn front_error(front: &[(f64, f64)], data: &[(f64, f64)]) -> f64 {
    let errors: Vec<f64> = data
        .iter()
        .filter(|d| d.0 <= DAM_END)
        .filter_map(|&(t, x)| {
            let k = front.partition_point(|f| f.0 < t);
            (k < front.len()).then(|| (front[k].1 - x).abs())
        })
        .collect();
    errors.iter().sum::<f64>() / errors.len().max(1) as f64
}

/// Fluid and walls of the hydrostatic tank (the water fills it to `TANK`, walls twice as high).
fn tank_particles(dp: f64, layers: &[ParticleKind]) -> ParticleSet<f64, 2> {
    let mut p = ParticleSet::new();
    p.fill_box(
        ParticleKind::Fluid,
        Vector::zeros(),
        Vector::from([TANK, TANK]),
        dp,
        1000.0,
    )
    .unwrap();
    p.fill_tank_walls(
        layers,
        Vector::zeros(),
        Vector::from([TANK, 2.0 * TANK]),
        dp,
        true,
        1000.0,
    )
    .unwrap();
    p
}

fn kinetic_share(p: &ParticleSet<f64, 2>) -> f64 {
    let ke: f64 = (0..p.len())
        .filter(|&i| p.kinds()[i].is_fluid())
        .map(|i| 0.5 * p.masses()[i] * p.velocities()[i].norm_squared())
        .sum();
    ke / (1000.0 * G * TANK * TANK * TANK / 2.0)
}

fn sph_params(
    c: &SphChange,
    dp: f64,
    height: f64,
    lo: Vector<f64, 2>,
    hi: Vector<f64, 2>,
) -> SphParameters<f64, 2> {
    let mut p = SphParameters::new(dp, height, lo, hi);
    if let Some(v) = c.cfl {
        p.cfl = v;
    }
    if let Some(alpha) = c.alpha {
        p.viscosity = Viscosity::Artificial { alpha };
    }
    if let Some(v) = c.coef_sound {
        p.coef_sound = v;
    }
    if let Some(delta) = c.delta {
        p.density_diffusion = if delta == 0.0 {
            DensityDiffusion::None
        } else {
            DensityDiffusion::MolteniColagrossi { delta }
        };
    }
    p.dt_min = 1e-4 * p.smoothing_length() / p.sound_speed();
    p
}

/// Steps `solver` to `t_end`, sampling the surge front every 0.01 s for the dam break (a
/// fluid neighbour within 3 spacings); returns the outcome without the case's accuracy, and
/// the front series.
fn march<S: Solver<f64, 2>>(
    solver: &mut S,
    particles: fn(&S) -> &ParticleSet<f64, 2>,
    steps: fn(&S) -> u64,
    (t_end, dam, spacing): (f64, bool, f64),
    started: Instant,
) -> (Outcome, Vec<(f64, f64)>) {
    let n = particles(solver).len();
    let mut front = Vec::new();
    let mut next = 0.0;
    let mut failure = None;
    while solver.time() < t_end {
        if dam && solver.time() >= next {
            if let Ok(Some(x)) = fluid_front(particles(solver), 3.0 * spacing, 0) {
                front.push((solver.time(), x));
            }
            next += 0.01;
        }
        if let Err(e) = solver.step() {
            failure = Some(e.to_string());
            break;
        }
    }
    let out = Outcome {
        failure,
        time: solver.time(),
        wall: started.elapsed().as_secs_f64(),
        particles: n,
        steps: steps(solver),
        ..Outcome::default()
    };
    (out, front)
}

fn run_sph_case<K: SphKernel<f64, 2> + 'static>(
    c: &SphChange,
    dam: bool,
    kernel: impl Fn(f64) -> K,
    data: &[(f64, f64)],
) -> Outcome {
    let dp = c.dp.unwrap_or(if dam { 0.05 } else { 0.025 });
    let layers = BoundaryModel::<f64, 2>::layer_kinds(&DynamicBoundary, 3.0 * dp, dp);
    let case = DamBreak2d::<f64>::koshizuka_oka();
    let (mut particles, params, t_end) = if dam {
        let (lo, hi) = case.domain(dp, layers.len());
        let params = sph_params(c, dp, case.column_height, lo, hi);
        (
            case.particles(dp, &layers, 1000.0).unwrap(),
            params,
            DAM_END,
        )
    } else {
        let margin = Vector::repeat(dp * (layers.len() as f64 + 2.0));
        let params = sph_params(
            c,
            dp,
            TANK,
            -margin,
            Vector::from([TANK, 2.0 * TANK]) + margin,
        );
        (tank_particles(dp, &layers), params, TANK_END)
    };
    for i in 0..particles.len() {
        let x = particles.positions()[i];
        let depth = if dam {
            case.depth_of_water_above(&x, dp)
        } else {
            (TANK - x.y).max(0.0)
        };
        particles.densities_mut()[i] = params.hydrostatic_density(depth);
    }
    let h = params.smoothing_length();
    let started = Instant::now();
    let mut solver =
        match SphSolver::with_kernel_and_boundary(particles, params, kernel(h), DynamicBoundary) {
            Ok(s) => s,
            Err(e) => {
                return Outcome {
                    failure: Some(e.to_string()),
                    ..Outcome::default()
                }
            }
        };
    let (mut out, front) = march(
        &mut solver,
        |s: &SphSolver<f64, 2, K>| s.particles(),
        |s: &SphSolver<f64, 2, K>| s.steps(),
        (t_end, dam, dp),
        started,
    );
    if dam {
        out.error = front_error(&front, data);
    } else {
        // Eq. (16) two spacings above the middle of the floor.
        let point = Vector::from([0.5 * TANK, 2.0 * dp]);
        let solid = solver.solid_count();
        let p = solver.particles();
        let pressure = shepard_pressure(
            solver.kernel(),
            solver.fluid_search(),
            solver.fluid_positions(),
            |b| Some(solver.parameters().pressure(p.densities()[solid + b])),
            &point,
        )
        .unwrap_or(0.0);
        out.error = (pressure / (1000.0 * G * (TANK - point.y)) - 1.0).abs();
        out.energy = kinetic_share(p);
    }
    out
}

fn run_mps_case(c: &MpsChange, dam: bool, data: &[(f64, f64)]) -> Outcome {
    let l0 = if dam { 0.05 } else { 0.025 };
    let case = DamBreak2d::<f64>::koshizuka_oka();
    let height = if dam { case.column_height } else { TANK };
    let mut params = MpsParameters::<2>::new(l0, height, Vector::zeros(), Vector::repeat(1.0));
    if let Some(v) = c.re {
        params.re_over_l0 = v;
    }
    if let Some(v) = c.compressibility {
        params.compressibility = v;
    }
    if let Some(v) = c.relaxation {
        params.relaxation = v;
    }
    if let Some(s) = c.surface {
        params.free_surface = s;
    }
    if c.no_collision {
        params.collision = None;
    }
    if let Some(v) = c.tolerance {
        params.tolerance = v;
    }
    if let Some(v) = c.source {
        params.source = v;
    }
    if let Some(v) = c.gradient {
        params.pressure_gradient = v;
    }
    if let (Some(cfl), TimeStep::Cfl { max_dt, .. }) = (c.cfl, params.time_step) {
        // The cap scales with the Courant number too, or it would hide it.
        params.time_step = TimeStep::Cfl {
            cfl,
            max_dt: max_dt * cfl / 0.2,
        };
    }
    let layers = BoundaryModel::<f64, 2>::layer_kinds(&WallAndDummy, params.effective_radius(), l0);
    let (particles, t_end) = if dam {
        (params.domain_min, params.domain_max) = case.domain(l0, layers.len());
        (case.particles(l0, &layers, 1000.0).unwrap(), DAM_END)
    } else {
        let margin = Vector::repeat(l0 * (layers.len() as f64 + 2.0));
        params.domain_min = -margin;
        params.domain_max = Vector::from([TANK, 2.0 * TANK]) + margin;
        (tank_particles(l0, &layers), TANK_END)
    };
    let started = Instant::now();
    let mut solver = match MpsSolver::new(particles, params) {
        Ok(s) => s,
        Err(e) => {
            return Outcome {
                failure: Some(e.to_string()),
                ..Outcome::default()
            }
        }
    };
    let (mut out, front) = march(
        &mut solver,
        |s: &MpsSolver<f64, 2>| s.particles(),
        |s: &MpsSolver<f64, 2>| s.steps(),
        (t_end, dam, l0),
        started,
    );
    if dam {
        out.error = front_error(&front, data);
    } else {
        // The wall particle nearest to the middle of the floor, against ρ g d with d measured
        // from the water surface (MPS's own surface sits l0/2 lower: a bias of l0 / 2H = 2.5 %).
        let p = solver.particles();
        let point = Vector::from([0.5 * TANK, 0.0]);
        let search: &CellList<f64, 2> = solver.neighbour_search();
        let pressure = nearest_pressure(
            search,
            p.positions(),
            |b| (p.kinds()[b] == ParticleKind::Wall).then(|| p.pressures()[b]),
            &point,
        )
        .unwrap_or(0.0);
        out.error = (pressure / (1000.0 * G * (TANK + 0.5 * l0)) - 1.0).abs();
        out.energy = kinetic_share(p);
    }
    out
}

/// A parameter value as the tables print it: small numbers in exponent form.
fn label(x: f64) -> String {
    if x != 0.0 && x.abs() < 1e-2 {
        format!("{x:e}")
    } else {
        x.to_string()
    }
}

fn points(quick: bool) -> Vec<Point> {
    let mut v = Vec::new();
    let sph = |parameter: &'static str, value: String, c: SphChange| Point {
        method: "SPH",
        parameter,
        value,
        sph: c,
        mps: MpsChange::default(),
    };
    let mps = |parameter: &'static str, value: String, c: MpsChange| Point {
        method: "MPS",
        parameter,
        value,
        sph: SphChange::default(),
        mps: c,
    };
    let cfls: &[f64] = if quick {
        &[0.2, 1.0]
    } else {
        &[0.05, 0.1, 0.2, 0.4, 0.7, 1.0]
    };
    for &x in cfls {
        v.push(sph(
            "CFL",
            label(x),
            SphChange {
                cfl: Some(x),
                ..Default::default()
            },
        ));
    }
    for &x in &[0.0, 1e-4, 1e-3, 1e-2, 0.1, 0.5] {
        v.push(sph(
            "alpha",
            label(x),
            SphChange {
                alpha: Some(x),
                ..Default::default()
            },
        ));
    }
    for &x in &[5.0, 10.0, 20.0, 40.0] {
        v.push(sph(
            "coef_sound",
            label(x),
            SphChange {
                coef_sound: Some(x),
                ..Default::default()
            },
        ));
    }
    for &x in &[0.0, 0.05, 0.1, 0.3, 1.0] {
        v.push(sph(
            "delta",
            label(x),
            SphChange {
                delta: Some(x),
                ..Default::default()
            },
        ));
    }
    for &x in &[0.1, 0.05, 0.025] {
        v.push(sph(
            "dp (dam; tank dp/2)",
            label(x),
            SphChange {
                dp: Some(x),
                ..Default::default()
            },
        ));
    }
    v.push(sph("kernel", "Wendland C2".into(), SphChange::default()));
    v.push(sph(
        "kernel",
        "cubic spline".into(),
        SphChange {
            cubic: true,
            ..Default::default()
        },
    ));
    for &x in cfls {
        v.push(mps(
            "CFL",
            label(x),
            MpsChange {
                cfl: Some(x),
                ..Default::default()
            },
        ));
    }
    // The pressure-equation options of issue 13, across the time step.
    for (parameter, source, gradient) in [
        (
            "CFL, higher-order source",
            Some(SourceTerm::HigherOrder),
            None,
        ),
        (
            "CFL, error-compensating source",
            Some(SourceTerm::ErrorCompensating),
            None,
        ),
        (
            "CFL, CMPS gradient",
            None,
            Some(PressureGradient::Symmetric),
        ),
    ] {
        for &x in cfls {
            v.push(mps(
                parameter,
                label(x),
                MpsChange {
                    cfl: Some(x),
                    source,
                    gradient,
                    ..Default::default()
                },
            ));
        }
    }
    for &x in &[0.0, 1e-9, 1e-8, 1e-7, 1e-6] {
        v.push(mps(
            "alpha_c",
            label(x),
            MpsChange {
                compressibility: Some(x),
                ..Default::default()
            },
        ));
    }
    for &x in &[0.001, 0.01, 0.1, 1.0] {
        v.push(mps(
            "gamma",
            label(x),
            MpsChange {
                relaxation: Some(x),
                ..Default::default()
            },
        ));
    }
    for &x in &[1.5, 2.1, 3.0, 4.0] {
        v.push(mps(
            "r_e / l0",
            label(x),
            MpsChange {
                re: Some(x),
                ..Default::default()
            },
        ));
    }
    for &beta in &[0.9, 0.95, 0.97, 0.99] {
        let surface = FreeSurface::Npcd {
            beta,
            centroid_threshold: 0.2,
            min_neighbours: 4,
        };
        v.push(mps(
            "NPCD beta",
            label(beta),
            MpsChange {
                surface: Some(surface),
                ..Default::default()
            },
        ));
    }
    v.push(mps(
        "surface rule",
        "n < 0.97 n0 only".into(),
        MpsChange {
            surface: Some(FreeSurface::NumberDensity { beta: 0.97 }),
            ..Default::default()
        },
    ));
    v.push(mps("collision", "on".into(), MpsChange::default()));
    v.push(mps(
        "collision",
        "off".into(),
        MpsChange {
            no_collision: true,
            ..Default::default()
        },
    ));
    for &x in &[1e-3, 1e-5, 1e-8, 1e-10] {
        v.push(mps(
            "PPE tolerance",
            label(x),
            MpsChange {
                tolerance: Some(x),
                ..Default::default()
            },
        ));
    }
    v
}

fn short(failure: &Option<String>) -> String {
    match failure {
        None => "ok".into(),
        Some(m) => {
            let m = m.replace(',', ";");
            if m.len() > 110 {
                format!(
                    "{}…",
                    &m[..m.char_indices().nth(110).map_or(m.len(), |c| c.0)]
                )
            } else {
                m
            }
        }
    }
}

fn main() {
    let args: Vec<String> = std::env::args().skip(1).collect();
    let quick = args.iter().any(|a| a == "--quick");
    // `--mps`: the MPS rows only.
    let mps_only = args.iter().any(|a| a == "--mps");
    let out = args
        .iter()
        .position(|a| a == "--out")
        .and_then(|k| args.get(k + 1))
        .map_or(PathBuf::from("out/stability"), PathBuf::from);
    std::fs::create_dir_all(&out).unwrap();
    let data = front_data();
    let mut csv = std::io::BufWriter::new(std::fs::File::create(out.join("sweep.csv")).unwrap());
    writeln!(csv, "method,parameter,value,stable,dam_front_error_m,dam_wall_s,dam_particles,dam_steps,dam_outcome,tank_pressure_error,tank_kinetic_share,tank_wall_s,tank_outcome").unwrap();
    let mut results = Vec::new();
    println!("| method | parameter | value | stable | dam front error (m) | dam wall (s) | tank p error | tank KE share | tank wall (s) | how it ended |");
    println!("|---|---|---|---|---|---|---|---|---|---|");
    for point in points(quick)
        .into_iter()
        .filter(|p| !mps_only || p.method == "MPS")
    {
        let (dam, tank) = if point.method == "SPH" {
            if point.sph.cubic {
                (
                    run_sph_case(
                        &point.sph,
                        true,
                        |h| CubicSpline::<f64, 2>::new(h).unwrap(),
                        &data,
                    ),
                    run_sph_case(
                        &point.sph,
                        false,
                        |h| CubicSpline::<f64, 2>::new(h).unwrap(),
                        &data,
                    ),
                )
            } else {
                let tank_change = SphChange {
                    dp: point.sph.dp.map(|d| d / 2.0),
                    ..point.sph
                };
                (
                    run_sph_case(
                        &point.sph,
                        true,
                        |h| WendlandC2::<f64, 2>::new(h).unwrap(),
                        &data,
                    ),
                    run_sph_case(
                        &tank_change,
                        false,
                        |h| WendlandC2::<f64, 2>::new(h).unwrap(),
                        &data,
                    ),
                )
            }
        } else {
            (
                run_mps_case(&point.mps, true, &data),
                run_mps_case(&point.mps, false, &data),
            )
        };
        let stable = dam.failure.is_none() && tank.failure.is_none() && tank.energy < 0.01;
        let ended = match (&dam.failure, &tank.failure) {
            (None, None) if tank.energy >= 0.01 => format!(
                "tank not at rest (KE {:.1} % of ρgH²W/2)",
                100.0 * tank.energy
            ),
            (None, None) => "completed".into(),
            (Some(_), _) => format!(
                "dam break at t = {:.3} s: {}",
                dam.time,
                short(&dam.failure)
            ),
            (None, Some(_)) => format!("tank at t = {:.3} s: {}", tank.time, short(&tank.failure)),
        };
        println!(
            "| {} | {} | {} | {} | {:.3} | {:.1} | {:.3} | {:.1e} | {:.1} | {} |",
            point.method,
            point.parameter,
            point.value,
            if stable { "yes" } else { "**no**" },
            dam.error,
            dam.wall,
            tank.error,
            tank.energy,
            tank.wall,
            ended
        );
        writeln!(
            csv,
            "{},{},{},{},{:.5},{:.2},{},{},{},{:.5},{:.3e},{:.2},{}",
            point.method,
            point.parameter,
            point.value,
            stable,
            dam.error,
            dam.wall,
            dam.particles,
            dam.steps,
            short(&dam.failure),
            tank.error,
            tank.energy,
            tank.wall,
            short(&tank.failure)
        )
        .unwrap();
        csv.flush().unwrap();
        results.push((point, stable, dam, tank));
    }
    draw_map(&out.join("stability_map.png"), &results);
}

/// A grid per method: one row per parameter, one cell per value, green when stable, red when
/// not, with the value and the dam-break front error written in the cell.
fn draw_map(path: &std::path::Path, results: &[(Point, bool, Outcome, Outcome)]) {
    meshfree::scene::plot::register_font();
    let mut rows: Vec<(&str, &str)> = Vec::new();
    for (p, ..) in results {
        if !rows.contains(&(p.method, p.parameter)) {
            rows.push((p.method, p.parameter));
        }
    }
    let (cell_w, cell_h, label_w) = (150, 34, 230);
    let width = label_w + 6 * cell_w + 20;
    let height = 60 + rows.len() as u32 * cell_h + 20;
    let root = BitMapBackend::new(path, (width, height)).into_drawing_area();
    root.fill(&WHITE).unwrap();
    let text = |s: &str, x: i32, y: i32, size: i32| {
        root.draw(&Text::new(
            s.to_string(),
            (x, y),
            ("sans-serif", size).into_font().color(&BLACK),
        ))
        .unwrap();
    };
    text("Stability map: one parameter changed from the defaults (green stable, red not); cell: value, front error (m)", 10, 10, 16);
    for (r, (method, parameter)) in rows.iter().enumerate() {
        let y = 50 + r as i32 * cell_h as i32;
        text(&format!("{method}: {parameter}"), 10, y + 10, 15);
        for (c, (p, stable, dam, _)) in results
            .iter()
            .filter(|(p, ..)| p.method == *method && p.parameter == *parameter)
            .enumerate()
        {
            let x = label_w as i32 + c as i32 * cell_w as i32;
            let colour = if *stable {
                RGBColor(170, 225, 170)
            } else {
                RGBColor(240, 150, 150)
            };
            root.draw(&Rectangle::new(
                [(x, y), (x + cell_w as i32 - 4, y + cell_h as i32 - 4)],
                colour.filled(),
            ))
            .unwrap();
            let error = if dam.failure.is_none() {
                format!("{:.2}", dam.error)
            } else {
                "—".into()
            };
            text(&format!("{}  {}", p.value, error), x + 6, y + 9, 14);
        }
    }
    root.present().unwrap();
}
