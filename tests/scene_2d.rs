//! 2D scenes: the same file format and builder as 3D ones, in the x–z plane, run by the same
//! run loop and `meshfree run`.

use crate::common;

use meshfree::cases::DamBreak2d;
use meshfree::core::{BoundaryModel, ParticleKind, ParticleSet};
use meshfree::mps::WallAndDummy;
use meshfree::scene::{
    run, ComputeBackend, Engine, Face, Method, ProbeSpec, RunOptions, Scene, SceneError, Shape,
};
use meshfree::sph::DynamicBoundary;
use std::path::{Path, PathBuf};

fn scene_file() -> Scene {
    Scene::from_file(Path::new(env!("CARGO_MANIFEST_DIR")).join("scenes/dambreak_2d.toml")).unwrap()
}

fn temp_dir(name: &str) -> PathBuf {
    let dir = std::env::temp_dir().join(format!("meshfree-2d-{}-{name}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    dir
}

/// Particles as sortable rows: kind, position and mass (and density for the fluid).
fn rows(p: &ParticleSet<f64, 2>) -> Vec<(u8, [f64; 2], f64, f64)> {
    let mut rows: Vec<_> = (0..p.len())
        .map(|i| {
            let x = p.positions()[i];
            let density = if p.kinds()[i].is_fluid() {
                p.densities()[i]
            } else {
                0.0
            };
            (p.kinds()[i] as u8, [x[0], x[1]], p.masses()[i], density)
        })
        .collect();
    rows.sort_by(|a, b| {
        (a.0, a.1[0], a.1[1])
            .partial_cmp(&(b.0, b.1[0], b.1[1]))
            .unwrap()
    });
    rows
}

/// The scene file and `DamBreak2d::koshizuka_oka` describe one case: the same particles (to
/// 1e-12 m: both put centres at (k + ½) dp from the tank's inner corner), masses and kinds
/// for both methods' layers, and for SPH the same hydrostatic fluid densities.
#[test]
fn the_2d_scene_file_builds_the_particles_of_the_2d_case() {
    let case = DamBreak2d::<f64>::koshizuka_oka();
    for method in [Method::Sph, Method::Mps] {
        let mut scene = scene_file();
        scene.method = method;
        scene.dp = 0.05;
        let generated = scene.initial_particles_in::<2>().unwrap();
        let layers = match method {
            Method::Sph => BoundaryModel::<f64, 2>::layer_kinds(
                &DynamicBoundary,
                2.0 * scene.sph_parameters_in::<2>().smoothing_length(),
                scene.dp,
            ),
            Method::Mps => BoundaryModel::<f64, 2>::layer_kinds(
                &WallAndDummy,
                scene.mps_parameters_in::<2>().effective_radius(),
                scene.dp,
            ),
        };
        let mut expected = case.particles(scene.dp, &layers, 1000.0).unwrap();
        if method == Method::Sph {
            let params = scene.sph_parameters_in::<2>();
            for i in 0..expected.len() {
                let depth = case.depth_of_water_above(&expected.positions()[i], scene.dp);
                expected.densities_mut()[i] = params.hydrostatic_density(depth);
            }
        }
        let (got, want) = (rows(&generated.particles), rows(&expected));
        assert_eq!(got.len(), want.len(), "{method:?}: particle count");
        for (g, w) in got.iter().zip(&want) {
            assert_eq!(g.0, w.0, "{method:?}: kinds");
            assert!(
                (g.1[0] - w.1[0]).abs() < 1e-12 && (g.1[1] - w.1[1]).abs() < 1e-12,
                "{method:?}: {g:?} vs {w:?}"
            );
            // ρ0 dp² multiplied in another order: equal to the last bit or two.
            assert!(
                (g.2 - w.2).abs() <= 1e-15 * w.2,
                "{method:?}: masses ρ0 dp²"
            );
            assert!(
                (g.3 - w.3).abs() <= 1e-12 * w.3.max(1.0),
                "{method:?}: {g:?} vs {w:?}"
            );
        }
        assert_eq!(
            generated.particles.count_of(ParticleKind::Fluid),
            800,
            "1 m × 2 m at 0.05 m"
        );
        let water = &generated.water[0];
        assert!(
            (water.realised_volume_m3 - 2.0).abs() < 1e-12,
            "an area in 2D: 800 × 0.05², {}",
            water.realised_volume_m3
        );
        assert_eq!(water.requested_volume_m3, 2.0);
        assert!(generated.warnings().is_empty(), "0.05 divides the column");
    }
}

/// The 2D dam break from its scene file through the run loop (both methods, dp = 0.04, to
/// 0.3 s): the front probe follows Koshizuka & Oka within the tolerances, and for their
/// reasons, of the solver tests `tests/sph_solver.rs::dam_break_front_follows_koshizuka_oka`
/// (SPH, 0.25 m) and `tests/mps_dambreak.rs` (MPS, 0.35 m): the experiment's gate release
/// delays its front, and a wrong gravity, pressure or wall moves the front by metres.
#[test]
fn the_2d_dam_break_runs_from_its_scene_file() {
    let data = common::read_pairs(&common::measured_data("koshizuka_oka_1996_front.csv"));
    for method in [Method::Sph, Method::Mps] {
        let mut scene = scene_file();
        scene.method = method;
        scene.dp = 0.04;
        scene.t_end = 0.3;
        let dir = temp_dir(method.name());
        scene.output.dir = Some(dir.display().to_string());
        scene.output.snapshot_interval = Some(0.15);
        let options = RunOptions {
            progress: false,
            ..RunOptions::default()
        };
        let summary = run(&scene, &options).unwrap();
        assert_eq!(summary.status, "completed");
        assert_eq!(summary.fluid_particles, 1250, "1 m × 2 m at 0.04 m");
        assert!(
            summary.files.iter().any(|f| f == "front.png"),
            "{:?}",
            summary.files
        );
        // Snapshots at 0, 0.15 and 0.3 s, every particle written with three coordinates.
        let vtu = std::fs::read(dir.join("snapshot_00002.vtu")).unwrap();
        let points = format!("NumberOfPoints=\"{}\"", summary.particles - summary.escaped);
        assert!(String::from_utf8_lossy(&vtu).contains(&points));
        let csv = std::fs::read_to_string(dir.join("probes.csv")).unwrap();
        let header: Vec<&str> = csv.lines().next().unwrap().split(',').collect();
        assert_eq!(header, ["time_s", "front_m", "H0_m"]);
        let series: Vec<(f64, f64, f64)> = csv
            .lines()
            .skip(1)
            .map(|l| {
                let v: Vec<f64> = l.split(',').map(|v| v.parse().unwrap()).collect();
                (v[0], v[1], v[2])
            })
            .collect();
        assert_eq!(series.len(), 31, "rows at 0, 0.01, …, 0.30 s");
        let (t0, front0, height0) = series[0];
        assert_eq!(t0, 0.0);
        assert!(
            (front0 - 0.98).abs() < 1e-9,
            "the last column's centre: {front0}"
        );
        assert!(
            (height0 - 2.0).abs() < 0.04,
            "the column at the wall: {height0}"
        );
        let front: Vec<(f64, f64)> = series.iter().map(|&(t, x, _)| (t, x)).collect();
        let tolerance = if method == Method::Sph { 0.25 } else { 0.35 };
        common::assert_front_follows(method.name(), &front, &data, 0.3, tolerance);
        let (_, _, height_end) = series[30];
        assert!(
            height_end < 1.8,
            "{method:?}: the column falls at the wall ({height_end} m at 0.3 s)"
        );
        std::fs::remove_dir_all(&dir).unwrap();
    }
}

/// Runs the `meshfree` command in the repository root; panics with its error output if it fails.
fn meshfree(args: &[&str]) {
    let output = std::process::Command::new(env!("CARGO_BIN_EXE_meshfree"))
        .args(args)
        .current_dir(env!("CARGO_MANIFEST_DIR"))
        .output()
        .unwrap();
    assert!(
        output.status.success(),
        "{}",
        String::from_utf8_lossy(&output.stderr)
    );
}

/// `meshfree run` reads the 2D scene file like a 3D one (probes, the summary, whose scene keeps
/// `dimensions = 2`, checkpoints), and `meshfree resume` goes on from its checkpoint.
#[test]
fn meshfree_run_takes_a_2d_scene_file() {
    let dir = temp_dir("cli");
    let out = dir.to_str().unwrap();
    meshfree(&[
        "run",
        "scenes/dambreak_2d.toml",
        "--dp",
        "0.1",
        "--t-end",
        "0.05",
        "--checkpoint-interval",
        "0.02",
        "--out",
        out,
        "--quiet",
    ]);
    let summary: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(dir.join("summary.json")).unwrap()).unwrap();
    assert_eq!(summary["status"], "completed");
    assert_eq!(summary["scene_definition"]["dimensions"], 2);
    assert_eq!(summary["fluid_particles"], 200, "1 m × 2 m at 0.1 m");
    // A 2D run resumes from its checkpoint like a 3D one: rows at 0, 0.01, …, 0.08 s.
    meshfree(&["resume", out, "--t-end", "0.08", "--quiet"]);
    let csv = std::fs::read_to_string(dir.join("probes.csv")).unwrap();
    let times: Vec<f64> = csv
        .lines()
        .skip(1)
        .map(|l| l.split(',').next().unwrap().parse().unwrap())
        .collect();
    assert_eq!(times.len(), 9, "{csv}");
    assert!((times[8] - 0.08).abs() < 1e-12);
    std::fs::remove_dir_all(&dir).unwrap();
}

/// What a 2D scene cannot be is refused by name, before anything is built.
#[test]
fn a_2d_scene_refuses_what_has_no_2d_meaning() {
    let field_of = |e: SceneError| match e {
        SceneError::Field { field, .. } => field,
        other => panic!("expected a field error, got {other}"),
    };
    let base = || {
        Scene::builder("plane", Method::Sph, 0.05, 0.1)
            .two_dimensional()
            .tank([0.0; 3], [1.0, 0.0, 1.0])
            .fluid_block(Shape::cuboid([0.0; 3], [0.4, 0.0, 0.4]))
    };
    assert!(base().build().is_ok());
    let off_plane = base()
        .with(|s| s.tank.as_mut().unwrap().max[1] = 0.5)
        .build()
        .unwrap_err();
    assert_eq!(field_of(off_plane), "tank.max");
    let cylinder = base()
        .solid(
            "post",
            Shape::Cylinder {
                base: [0.7, 0.0, 0.0],
                radius: 0.05,
                height: 0.2,
            },
        )
        .build()
        .unwrap_err();
    assert_eq!(field_of(cylinder), "solid[0].shape");
    let across = base()
        .probe(ProbeSpec::Force {
            name: "F".into(),
            solid: "tank".into(),
            face: Face::MinY,
            component: None,
        })
        .build()
        .unwrap_err();
    assert_eq!(field_of(across), "probe[0].face");
    let four = base().with(|s| s.dimensions = 4).build().unwrap_err();
    assert_eq!(field_of(four), "dimensions");

    let scene = base().build().unwrap();
    assert_eq!(field_of(Engine::build(&scene).err().unwrap()), "dimensions");
    assert!(scene.initial_particles().is_err(), "a 2D scene is not 3D");
    match Engine::<2>::build_in(&scene, ComputeBackend::Gpu) {
        Err(SceneError::Backend(message)) => assert!(message.contains("3D"), "{message}"),
        other => panic!("the GPU runs 3D scenes only: {:?}", other.err()),
    }
    let text = scene.to_toml().unwrap();
    assert!(text.contains("dimensions = 2"), "{text}");
    assert_eq!(
        Scene::from_toml(&text).unwrap(),
        scene,
        "the file round-trips"
    );
}
