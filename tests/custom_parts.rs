//! Runs `examples/custom_parts.rs` (the proof that a downstream crate can swap the kernel, the
//! boundary model, add a probe and hand the scene engine its own solver) and checks what it
//! produced.

use crate::common;

#[allow(dead_code)]
#[path = "../examples/custom_parts.rs"]
mod example;

use example::WendlandC6;
use meshfree::core::SphKernel;

/// The user's kernel is a kernel: unit integral and a gradient that is the derivative of its
/// value. Midpoint quadrature over 20,000 shells is exact to ~1e-9 for this smooth
/// polynomial; the central difference of step 1e-6 h to ~1e-8 relative.
#[test]
fn the_users_kernel_integrates_to_one_and_its_gradient_is_its_derivative() {
    let kernel = WendlandC6::new(0.03);
    let (support, n) = (kernel.support_radius(), 20_000);
    let dr = support / n as f64;
    let integral: f64 = (0..n)
        .map(|k| {
            let r = (k as f64 + 0.5) * dr;
            4.0 * std::f64::consts::PI * r * r * kernel.value(r) * dr
        })
        .sum();
    assert!((integral - 1.0).abs() < 1e-6, "∫W dV = {integral}");
    for q in [0.1, 0.5, 1.0, 1.5, 1.9] {
        let r = q * kernel.smoothing_length();
        let step = 1e-6 * kernel.smoothing_length();
        let numeric = (kernel.value(r + step) - kernel.value(r - step)) / (2.0 * step);
        let exact = kernel.derivative(r);
        assert!(
            (numeric - exact).abs() < 1e-6 * exact.abs(),
            "q = {q}: dW/dr {exact}, central difference {numeric}"
        );
    }
}

/// The three solvers (SPH, MPS and the user's SPH with its own kernel and wall, wrapped in the
/// user's timing solver) run through the scene engine with the scene's probes and the user's.
#[test]
fn the_scene_engine_runs_boxed_builtin_and_user_solvers_with_a_user_probe() {
    let out = std::env::temp_dir().join(format!("meshfree-custom-parts-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&out);
    let t_end = 0.3;
    let outcomes = example::run_all(&out, 0.1, t_end).unwrap();
    assert_eq!(outcomes.len(), 3);
    assert!(
        outcomes[2].wall_passes.is_some_and(|p| p > 0),
        "the user's wall never ran"
    );
    let mut fronts = Vec::new();
    for o in &outcomes {
        let s = &o.summary;
        assert_eq!(s.status, "completed", "{}", o.solver);
        if let Some(passes) = o.wall_passes {
            // The user's wall ran before each of the two interactions of every step.
            assert_eq!(passes, 2 * s.steps, "{}", o.solver);
        }
        // The CPU solvers' last step lands on t_end (the wrapper passes set_end_time on).
        assert_eq!(s.simulated_time_s, t_end, "{}", o.solver);
        let csv = std::fs::read_to_string(o.dir.join("probes.csv")).unwrap();
        let header: Vec<&str> = csv.lines().next().unwrap().split(',').collect();
        assert_eq!(header.first(), Some(&"time_s"));
        assert_eq!(
            &header[header.len() - 2..],
            ["front_m", "state_time_s"],
            "{}",
            o.solver
        );
        assert!(header.contains(&"H2_m") && header.contains(&"P1_Pa"));
        let rows: Vec<Vec<f64>> = csv
            .lines()
            .skip(1)
            .map(|l| l.split(',').map(|v| v.parse().unwrap()).collect())
            .collect();
        // One row at every multiple of the 0.001 s interval, both ends included, even for MPS
        // at dp 0.1, which steps ~6 ms: each row interpolated linearly between the steps
        // around its time, so the clock probe reads the row's time (to the 7 digits of the
        // file).
        assert_eq!(rows.len(), 301, "{}", o.solver);
        for (k, r) in rows.iter().enumerate() {
            let t = k as f64 * 0.001;
            assert!((r[0] - t).abs() < 1e-9, "{}: row {k} at {}", o.solver, r[0]);
            let clock = r[header.len() - 1];
            assert!(
                (clock - t).abs() < 1e-6 * t.max(1e-3),
                "{}: row {k}: clock {clock}",
                o.solver
            );
        }
        let end = rows.last().unwrap();
        let (first, last) = (rows[0][header.len() - 2], end[header.len() - 2]);
        println!("{}: front {first:.3} m → {last:.3} m", o.solver);
        fronts.push((first, last));
    }
    // The column (front at x = 1.992 m, 0.55 m high) collapses: by 0.3 s the front has run
    // ~0.5 m in either method (√(2gH)·t ≈ 1 m is the upper bound of a shallow-water surge).
    for (first, last) in &fronts {
        assert!((first - 1.992).abs() < 0.1, "front at t = 0: {first}");
        assert!(
            first - last > 0.25 && first - last < 1.0,
            "front {first} → {last}"
        );
    }
    let _ = std::fs::remove_dir_all(&out);
}

/// The user's repulsive wall (Monaghan & Kajtar 2009, through the wall-force hook) on the 2D
/// dam break next to DBC and mDBC, dp 0.05, to 0.62 s: it holds the water (no particle lost,
/// none below the floor's surface), its hooks ran at every stage and pushed, its front
/// follows DBC's within 0.25 m and the Koshizuka & Oka data within 0.3 m.
///
/// Tolerance: the SPH solver tests' 0.25 m against the data (`tests/sph_solver.rs` says why
/// the front leads) holds for DBC (largest lead 0.19 m) and mDBC (0.20 m); the repulsive wall
/// leads by up to 0.27 m (at 0.27 s; likely, not measured: its bottom row stands further off
/// the floor, where the wall's viscous pairs are weaker). 0.3 m still fails for a wall that lets the water through or
/// throws it (a K of the front's v², 2 g H, runs 0.41 m ahead).
#[test]
fn the_repulsive_wall_holds_the_dam_break_and_its_front_follows_dbc_and_the_data() {
    let data = common::read_pairs(&common::measured_data("koshizuka_oka_1996_front.csv"));
    let runs = example::dam_break_walls(0.05, 0.62).unwrap();
    let names: Vec<&str> = runs.iter().map(|r| r.wall).collect();
    assert_eq!(
        names,
        ["DBC", "mDBC", "Monaghan-Kajtar", "DBC, counted search"]
    );
    for r in &runs {
        assert_eq!(r.fluid.0, r.fluid.1, "{}: particles lost", r.wall);
        assert!(
            r.lowest > 0.0,
            "{}: a particle {} m below the floor",
            r.wall,
            r.lowest
        );
        common::assert_front_follows(r.wall, &r.front, &data, 0.6, 0.3);
    }
    let (passes, pushes, largest) = runs[2].repulsion.unwrap();
    // Symplectic: two interactions a step, each with its density pass and its force pass.
    assert_eq!((passes, pushes), (2 * runs[2].steps, 2 * runs[2].steps));
    // It holds 2 m of water: its pushes reach well past gravity.
    assert!(largest > 10.0 * 9.81, "largest push {largest} m/s²");
    let dbc = &runs[0].front;
    for (&(t, x), &(_, x_dbc)) in runs[2].front.iter().zip(dbc) {
        assert!(
            (x - x_dbc).abs() < 0.25,
            "t = {t:.2}: front {x} against DBC's {x_dbc}"
        );
    }
    // The user's hooks on the cell list count without changing a bit: every query went to the
    // cell list's own method (a fallback to a trait default would visit in another order).
    let counted = &runs[3];
    assert_eq!(
        counted.front, runs[0].front,
        "the hooked search changed the run"
    );
    assert_eq!(counted.steps, runs[0].steps);
    let (queries, rebuilds) = counted.search.unwrap();
    // Each of a step's two interactions asks for every fluid particle's neighbours at least
    // once; the search is rebuilt at the start and at most once a stage (two a step: the
    // Symplectic scheme moves the particles at its half step and at its end).
    let fluid = counted.fluid.0 as u64;
    assert!(
        queries >= 2 * fluid * counted.steps,
        "{queries} queries for {fluid} particles over {} steps",
        counted.steps
    );
    assert!(
        (1..=2 * counted.steps + 1).contains(&rebuilds),
        "{rebuilds} rebuilds in {} steps",
        counted.steps
    );
}
