//! `--backend gpu` through the scene layer: the Kleefsman dam break's probes on the GPU follow
//! the CPU's, the Aureli flume's gate rises on the GPU, and scenes the GPU backend cannot run
//! are refused with what to do instead; a killed GPU run resumes from its checkpoint.
//! Skips (loudly) only where no GPU adapter exists at all.

use crate::common;

use meshfree::gpu::{GpuContext, GpuError};
use meshfree::scene::{
    cases, run, run_engine, ComputeBackend, Engine, GpuEngine, Method, ProbeSet, RunOptions,
    SceneError,
};

fn adapter_exists() -> bool {
    match GpuContext::new() {
        Ok(c) => {
            println!("adapter: {}", c.description());
            true
        }
        Err(GpuError::NoAdapter { tried, reason }) => {
            eprintln!(
                "\n*** SKIPPED: no GPU adapter at all (backends tried: {tried}; {reason}) ***\n"
            );
            false
        }
        Err(e) => panic!("GPU context failed: {e}"),
    }
}

fn temp_dir(name: &str) -> std::path::PathBuf {
    let dir =
        std::env::temp_dir().join(format!("meshfree-scene-gpu-{name}-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    dir
}

fn column(csv: &str, name: &str) -> Vec<f64> {
    let mut lines = csv.lines();
    let header: Vec<&str> = lines.next().unwrap().split(',').collect();
    let k = header.iter().position(|&h| h == name).unwrap();
    lines
        .map(|l| l.split(',').nth(k).unwrap().parse().unwrap())
        .collect()
}

#[test]
fn kleefsman_probes_on_the_gpu_follow_the_cpu() {
    kleefsman_on_both_backends("dbc");
}

#[test]
fn kleefsman_probes_with_mdbc_on_the_gpu_follow_the_cpu() {
    kleefsman_on_both_backends("mdbc");
}

fn kleefsman_on_both_backends(boundary: &str) {
    if !adapter_exists() {
        return;
    }
    // dp 0.1 m: 4,029 particles; 0.05 s is ~90 steps, 51 probe rows.
    let mut rows = Vec::new();
    for backend in [ComputeBackend::Cpu, ComputeBackend::Gpu] {
        let dir = temp_dir(&format!("{backend:?}_{boundary}"));
        let mut scene = cases::kleefsman(Method::Sph, 0.1, 0.05).unwrap();
        scene.sph.boundary = Some(boundary.into());
        scene.output.dir = Some(dir.display().to_string());
        let options = RunOptions {
            progress: false,
            backend,
            ..Default::default()
        };
        let summary = run(&scene, &options).unwrap();
        println!(
            "{}: {} particles, {} steps, {:.2} s wall",
            summary.backend, summary.particles, summary.steps, summary.wall_time_s
        );
        assert!(summary
            .backend
            .starts_with(if backend == ComputeBackend::Gpu {
                "gpu"
            } else {
                "cpu"
            }));
        rows.push((
            summary.steps,
            std::fs::read_to_string(dir.join("probes.csv")).unwrap(),
        ));
        let _ = std::fs::remove_dir_all(&dir);
    }
    let (cpu, gpu) = (&rows[0], &rows[1]);
    assert_eq!(cpu.1.lines().count(), gpu.1.lines().count(), "probe rows");
    // The GPU runs f32, the CPU f64: same steps up to rounding of Δt, probes within 2 % of
    // their series' largest value (H4 and P-sensors at the column's foot are wet from t = 0).
    assert!(
        (cpu.0 as i64 - gpu.0 as i64).abs() <= 1,
        "steps {} vs {}",
        cpu.0,
        gpu.0
    );
    for name in ["H4_m", "time_s"] {
        let (a, b) = (column(&cpu.1, name), column(&gpu.1, name));
        let scale = a.iter().fold(0.0f64, |m, x| m.max(x.abs()));
        let worst = a
            .iter()
            .zip(&b)
            .map(|(x, y)| (x - y).abs())
            .fold(0.0, f64::max)
            / scale;
        println!("{boundary} {name}: worst difference {worst:.2e} of the series' largest value {scale:.4}");
        assert!(scale > 0.0 && worst < 0.02, "{name}: {worst}");
    }
}

#[test]
fn what_the_gpu_backend_cannot_run_is_refused_with_the_alternative() {
    // MPS: no GPU backend at all (no adapter needed to say so).
    let scene = cases::kleefsman(Method::Mps, 0.1, 0.01).unwrap();
    let e = Engine::build_on(&scene, ComputeBackend::Gpu)
        .err()
        .expect("refused");
    assert!(
        matches!(&e, SceneError::Backend(m) if m.contains("--backend cpu")),
        "{e}"
    );
    assert_eq!(
        "gpu".parse::<ComputeBackend>().unwrap(),
        ComputeBackend::Gpu
    );
    // mDBC runs on the GPU with the wall's velocity only.
    let mut scene = cases::kleefsman(Method::Sph, 0.1, 0.01).unwrap();
    scene.sph.boundary = Some("mdbc".into());
    scene.sph.slip = Some("no_slip".into());
    let e = Engine::build_on(&scene, ComputeBackend::Gpu)
        .err()
        .expect("refused");
    assert!(
        matches!(&e, SceneError::Backend(m) if m.contains("--backend cpu") && m.contains("slip")),
        "{e}"
    );
    let e = "cuda".parse::<ComputeBackend>().unwrap_err();
    assert!(e.to_string().contains("cuda"), "{e}");
}

#[test]
fn the_aureli_gate_rises_on_the_gpu() {
    if !adapter_exists() {
        return;
    }
    let scene = cases::AureliFlume::default()
        .scene(Method::Sph, 0.04, 0.02)
        .unwrap();
    let (mut engine, generated) = Engine::build_on(&scene, ComputeBackend::Gpu).unwrap();
    let gate = generated.solid_ids(0);
    while engine.time() < scene.t_end {
        engine.advance_to(scene.t_end).unwrap();
    }
    let lift = 1.25 * engine.time().min(0.24);
    let p = engine.particles().unwrap();
    let index: std::collections::HashMap<u32, usize> =
        (0..p.len()).map(|i| (p.ids()[i], i)).collect();
    for &id in &gate {
        let z0 = generated.particles.positions()[id as usize].z;
        let z = p.positions()[index[&id]].z;
        // f32 positions of a gate ~1 m from the origin: 1e-5 m.
        assert!(
            (z - z0 - lift).abs() < 1e-5,
            "gate particle {id}: z {z} from {z0}, lift {lift}"
        );
    }
    let n = gate.len();
    println!(
        "{n} gate particles lifted {lift:.4} m on {}",
        engine.backend_description()
    );
}

/// A GPU run with checkpoints, killed (SIGKILL) after its first one and resumed, against the
/// same run uninterrupted: the same rows, and values within f32 rounding. The resumed device
/// starts in host order where the uninterrupted one had its own sorted order, so sums run in
/// another order: seen on lavapipe, sample times 1e-6 s apart and H4 1e-7 m apart, pressures
/// equal. Tolerance: 1e-4 s on times (a tenth of the probe interval), and per column 1e-3 of
/// the column's largest magnitude (plus 1e-6 for columns that stay near zero).
#[test]
fn a_killed_gpu_run_resumes_from_its_checkpoint() {
    if !adapter_exists() {
        return;
    }
    let binary = env!("CARGO_BIN_EXE_meshfree");
    let scene = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("scenes/kleefsman.toml");
    let args = |out: &std::path::Path| {
        let mut command = std::process::Command::new(binary);
        command
            .args([
                "run",
                scene.to_str().unwrap(),
                "--quiet",
                "--backend",
                "gpu",
            ])
            .args([
                "--dp",
                "0.1",
                "--t-end",
                "0.06",
                "--checkpoint-interval",
                "0.02",
            ])
            .arg("--out")
            .arg(out)
            .current_dir(env!("CARGO_MANIFEST_DIR"));
        command
    };
    let whole = temp_dir("resume_whole");
    assert!(args(&whole).status().unwrap().success());
    let killed = temp_dir("resume_killed");
    let child = args(&killed)
        .stdout(std::process::Stdio::null())
        .stderr(std::process::Stdio::null())
        .spawn()
        .unwrap();
    common::kill_at_checkpoint_and_resume(
        binary,
        child,
        &killed,
        std::time::Duration::from_secs(300),
    );
    let a = std::fs::read_to_string(whole.join("probes.csv")).unwrap();
    let b = std::fs::read_to_string(killed.join("probes.csv")).unwrap();
    assert_eq!(a.lines().count(), b.lines().count());
    let header: Vec<&str> = a.lines().next().unwrap().split(',').collect();
    for name in &header {
        let (x, y) = (column(&a, name), column(&b, name));
        let scale = x.iter().fold(0.0f64, |m, v| m.max(v.abs()));
        let tolerance = if *name == "time_s" {
            1e-4
        } else {
            1e-3 * scale + 1e-6
        };
        let worst = x
            .iter()
            .zip(&y)
            .map(|(p, q)| (p - q).abs())
            .fold(0.0, f64::max);
        assert!(worst <= tolerance, "{name}: {worst} > {tolerance}");
    }
}

/// The GPU's last step is shortened on the device to land on `t_end`, as the CPU's is (to the
/// two-float clock's rounding: 1e-12 s is a thousand times what it shows).
#[test]
fn the_last_gpu_step_lands_on_t_end() {
    if !adapter_exists() {
        return;
    }
    let mut scene = cases::kleefsman(Method::Sph, 0.1, 0.0123).unwrap();
    scene.output.dir = Some(temp_dir("t_end").display().to_string());
    let options = RunOptions {
        progress: false,
        backend: ComputeBackend::Gpu,
        ..Default::default()
    };
    let summary = run(&scene, &options).unwrap();
    assert!(
        (summary.simulated_time_s - 0.0123).abs() < 1e-12,
        "{}",
        summary.simulated_time_s
    );
    // The same GPU solver built by hand through the public type and driven by the same loop:
    // the same rows, byte for byte.
    let by_hand_dir = temp_dir("t_end_by_hand");
    let mut by_hand = scene.clone();
    by_hand.output.dir = Some(by_hand_dir.display().to_string());
    let generated = by_hand.initial_particles().unwrap();
    let engine = Engine::from_gpu(GpuEngine::for_scene(&by_hand, &generated).unwrap());
    let probes = ProbeSet::new(&by_hand, &generated).unwrap();
    let again = run_engine(&by_hand, engine, generated, probes, &options).unwrap();
    assert!(again.backend.starts_with("gpu"), "{}", again.backend);
    assert_eq!(again.steps, summary.steps);
    let read = |dir: &std::path::Path| std::fs::read(dir.join("probes.csv")).unwrap();
    assert_eq!(read(&by_hand_dir), read(&scene.output_dir()));
}
