//! Runs `examples/custom_parts.rs` (the proof that a downstream crate can swap the kernel, the
//! boundary model, add a probe and hand the scene engine its own solver) and checks what it
//! produced.

#[allow(dead_code)]
#[path = "../examples/custom_parts.rs"]
mod custom_parts;

use custom_parts::WendlandC6;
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
    let outcomes = custom_parts::run_all(&out, 0.1, t_end).unwrap();
    assert_eq!(outcomes.len(), 3);
    let mut fronts = Vec::new();
    for o in &outcomes {
        let s = &o.summary;
        assert_eq!(s.status, "completed", "{}", o.solver);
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
