//! The light run loop (`meshfree::run`, a default feature) from outside: a solver built by
//! hand, in f64 and in f32, driven to its end with a library probe and a user's, writing
//! `probes.csv` and VTU snapshots, in a build that has none of the scene layer's crates.

#[allow(dead_code)]
#[path = "../examples/light_loop.rs"]
mod light_loop;

use light_loop::dam_break;
use meshfree::run::{RunError, RunLoop};
use std::path::{Path, PathBuf};

fn rows(path: &Path) -> Vec<Vec<f64>> {
    std::fs::read_to_string(path)
        .unwrap()
        .lines()
        .skip(1)
        .map(|l| l.split(',').map(|v| v.parse().unwrap()).collect())
        .collect()
}

fn scratch(name: &str) -> PathBuf {
    let dir =
        std::env::temp_dir().join(format!("meshfree-light-run-{name}-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    dir
}

/// f64 and f32 SPH through the same loop to 0.2 s: a row at every 0.01 s (exact times, both
/// ends), five snapshots listed in the PVD with every particle, the solver landing on the
/// end, the two precisions' rows alike.
///
/// Tolerance: the f32 and f64 runs differ by rounding only, which a dam break's 0.2 s of
/// collapse amplifies little: the front agrees within half a spacing (0.025 m) and the gauge
/// within one (0.05 m, the gauge reads whole kernel-fraction steps of 0.01 m near the
/// surface).
#[test]
fn the_light_loop_runs_f64_and_f32_solvers_and_writes_rows_and_snapshots() {
    let t_end = 0.2;
    let mut outputs = Vec::new();
    for (name, dir) in [("f64", scratch("f64")), ("f32", scratch("f32"))] {
        let (steps, time, n, report) = if name == "f64" {
            let (s, n, report) = dam_break::<f64>(&dir, t_end).unwrap();
            (s.steps(), s.time(), n, report)
        } else {
            let (s, n, report) = dam_break::<f32>(&dir, t_end).unwrap();
            (s.steps(), f64::from(s.time()), n, report)
        };
        // The loop reports what it did: its steps, and particle-steps/s over every particle.
        assert_eq!(report.steps, steps, "{name}");
        let rate = n as f64 * report.steps as f64 / report.wall_s;
        assert!(
            (report.particle_steps_per_s / rate - 1.0).abs() < 1e-9,
            "{report:?}"
        );
        assert!(steps > 50, "{name}: {steps} steps");
        assert!((time - t_end).abs() < 1e-6, "{name}: ended at {time}");
        let csv = std::fs::read_to_string(dir.join("probes.csv")).unwrap();
        assert!(csv.starts_with("time_s,H_m,front_m\n"), "{name}");
        let rows = rows(&dir.join("probes.csv"));
        assert_eq!(rows.len(), 21, "{name}");
        for (k, r) in rows.iter().enumerate() {
            assert!(
                (r[0] - 0.01 * k as f64).abs() < 1e-9,
                "{name}: row {k} at {}",
                r[0]
            );
        }
        // At t = 0 the column stands 2 m high with its front at x = 1 − dp/2.
        assert!(
            (rows[0][1] - 2.0).abs() < 0.05,
            "{name}: H(0) = {}",
            rows[0][1]
        );
        assert!(
            (rows[0][2] - 0.975).abs() < 1e-6,
            "{name}: front(0) = {}",
            rows[0][2]
        );
        assert!(
            rows[20][2] > 1.2,
            "{name}: the front has not moved: {}",
            rows[20][2]
        );
        let pvd = std::fs::read_to_string(dir.join("snapshots.pvd")).unwrap();
        assert_eq!(pvd.matches("<DataSet").count(), 5, "{name}: {pvd}");
        for k in 0..5 {
            let vtu = std::fs::read(dir.join(format!("snapshot_{k:05}.vtu"))).unwrap();
            let head = String::from_utf8_lossy(&vtu[..400.min(vtu.len())]).to_string();
            assert!(
                head.contains(&format!("NumberOfPoints=\"{n}\"")),
                "{name}: {head}"
            );
        }
        outputs.push(rows);
        let _ = std::fs::remove_dir_all(&dir);
    }
    for (a, b) in outputs[0].iter().zip(&outputs[1]) {
        assert!(
            (a[2] - b[2]).abs() < 0.025,
            "t = {}: fronts {} and {}",
            a[0],
            a[2],
            b[2]
        );
        assert!(
            (a[1] - b[1]).abs() < 0.05,
            "t = {}: gauges {} and {}",
            a[0],
            a[1],
            b[1]
        );
    }
}

/// A bad setting is a typed error naming the field, before anything is written.
#[test]
fn the_light_loop_refuses_bad_settings_by_name() {
    let dir = scratch("bad");
    let err = RunLoop::<f64, 2>::new(&dir, f64::NAN).err().unwrap();
    assert!(
        matches!(err, RunError::Setting { field: "end", .. }),
        "{err}"
    );
    let err = RunLoop::<f64, 2>::new(&dir, 1.0)
        .unwrap()
        .probe_every(0.0)
        .err()
        .unwrap();
    assert!(err.to_string().contains("probe_interval"), "{err}");
    let err = RunLoop::<f64, 2>::new(&dir, 1.0)
        .unwrap()
        .snapshot_every(-1.0)
        .err()
        .unwrap();
    assert!(err.to_string().contains("snapshot_interval"), "{err}");
    assert!(!dir.exists());
    // It converts into the facade's one error type.
    let _: meshfree::Error = err.into();
}

/// A library user's build with the default features pulls none of the scene layer's crates
/// (the goal of the light loop): `cargo tree` of the facade's normal dependencies, offline.
#[test]
fn the_default_build_pulls_none_of_the_scene_crates() {
    let cargo = std::env::var("CARGO").unwrap_or_else(|_| "cargo".into());
    let tree_of = |offline: bool| {
        let mut c = std::process::Command::new(&cargo);
        c.args(["tree", "-p", "meshfree", "-e", "normal", "--prefix", "none"]);
        if offline {
            c.arg("--offline");
        }
        c.current_dir(env!("CARGO_MANIFEST_DIR"))
            .output()
            .expect("cargo tree runs")
    };
    // Offline first (the build has fetched what the host needs); online where a package the
    // tree lists was never downloaded here.
    let out = match tree_of(true) {
        out if out.status.success() => out,
        _ => tree_of(false),
    };
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let tree = String::from_utf8_lossy(&out.stdout);
    let names: Vec<&str> = tree
        .lines()
        .filter_map(|l| l.split_whitespace().next())
        .collect();
    assert!(names.contains(&"meshfree-run"), "{tree}");
    for heavy in [
        "parry3d",
        "plotters",
        "toml",
        "serde",
        "indicatif",
        "wgpu",
        "mpi",
    ] {
        assert!(
            !names.contains(&heavy),
            "the default build pulls {heavy}:\n{tree}"
        );
    }
}
