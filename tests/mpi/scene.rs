//! `mpirun -np N meshfree run / resume`: the scene layer decomposed (issue 33, items 5–7), run
//! through the command as a user runs it and compared with the same scene in one process.

use std::path::{Path, PathBuf};
use std::process::{Child, Command, Output, Stdio};
use std::time::{Duration, Instant};

const BINARY: &str = env!("CARGO_BIN_EXE_meshfree");

/// The 2D dam break of `scenes/dambreak_2d.toml` (Koshizuka & Oka's column, a surge-front
/// probe and a gauge) with pressure sensors on the left wall and the floor (both readings),
/// its comparison data found from anywhere, with snapshots every `snapshot_s` if given, and,
/// with `gate`, the column held by a gate that rises from the floor at 3 m/s (an imposed
/// motion, as `scenes/aureli.toml`'s).
fn scene_file(dir: &Path, snapshot_s: Option<f64>, gate: bool) -> PathBuf {
    scene_file_with(dir, snapshot_s, gate, true)
}

/// [`scene_file`], with or without the force probes (SPH's are read from particles gathered
/// to rank 0; without them every probe is read across the ranks, each over its own particles).
fn scene_file_with(dir: &Path, snapshot_s: Option<f64>, gate: bool, forces: bool) -> PathBuf {
    let root = env!("CARGO_MANIFEST_DIR");
    let mut text = std::fs::read_to_string(format!("{root}/scenes/dambreak_2d.toml"))
        .unwrap()
        .replace("file = \"../data/", &format!("file = \"{root}/data/"));
    if let Some(every) = snapshot_s {
        text = text.replace(
            "probe_interval = 0.01",
            &format!("probe_interval = 0.01\nsnapshot_interval = {every}"),
        );
        assert!(text.contains("snapshot_interval"));
    }
    for (name, position, normal) in [
        ("Pwall", "[0.0, 0.0, 0.3]", "[1.0, 0.0, 0.0]"),
        ("Pfloor", "[0.5, 0.0, 0.0]", "[0.0, 0.0, 1.0]"),
    ] {
        for (reading, suffix) in [("", "e"), ("reading = \"surface\"\n", "s")] {
            text.push_str(&format!(
                "\n[[probe]]\ntype = \"pressure\"\nname = \"{name}{suffix}\"\n{reading}\
                 position = {position}\nnormal = {normal}\n"
            ));
        }
    }
    // The forces on the wall behind the column and on the floor: the probe that reads solids.
    if forces {
        text.push_str(
            "\n[[probe]]\ntype = \"force\"\nname = \"Fleft\"\nsolid = \"tank\"\nface = \"-x\"\n\
             \n[[probe]]\ntype = \"force\"\nname = \"Ffloor\"\nsolid = \"tank\"\nface = \"-z\"\n",
        );
    }
    if gate {
        text.push_str(
            "\n[[solid]]\nname = \"gate\"\n\n[solid.shape]\ntype = \"cuboid\"\n\
             min = [1.0, 0.0, 0.0]\nmax = [1.08, 0.0, 2.2]\n\n[solid.motion]\n\
             velocity = [0.0, 0.0, 3.0]\nstart = 0.0\nstop = 0.2\n",
        );
    }
    let path = dir.join(if forces {
        "scene.toml"
    } else {
        "scene-no-forces.toml"
    });
    std::fs::write(&path, text).unwrap();
    path
}

fn fresh_dir(name: &str) -> PathBuf {
    let dir =
        std::env::temp_dir().join(format!("meshfree-mpi-scene-{}-{name}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).unwrap();
    dir
}

/// `meshfree ARGS` on `ranks` ranks (`None`: one process, no mpirun).
fn command(ranks: Option<usize>, args: &[&str]) -> Command {
    let mut c = match ranks {
        None => Command::new(BINARY),
        Some(n) => {
            let mut c = Command::new("mpirun");
            // A rank that waits gives its core up (see `launch::spawn_ranks`).
            c.env("OMPI_MCA_mpi_yield_when_idle", "1");
            c.args([
                "--allow-run-as-root",
                "--oversubscribe",
                "--bind-to",
                "none",
                "-np",
            ])
            .arg(n.to_string())
            .arg(BINARY);
            c
        }
    };
    c.args(args)
        .env("RAYON_NUM_THREADS", "1")
        .stdout(Stdio::piped())
        .stderr(Stdio::piped());
    c
}

/// Waits for `child`, failing the test if it is still running after `limit` (a hang).
fn finish(mut child: Child, limit: Duration, what: &str) -> Output {
    let started = Instant::now();
    while child.try_wait().unwrap().is_none() {
        if started.elapsed() > limit {
            child.kill().unwrap();
            panic!("{what}: still running after {limit:?}, a hang");
        }
        std::thread::sleep(Duration::from_millis(50));
    }
    child.wait_with_output().unwrap()
}

fn meshfree(ranks: Option<usize>, args: &[&str], limit: Duration) -> (bool, String) {
    let _job = ranks.map(|_| crate::launch::one_job());
    let child = command(ranks, args)
        .spawn()
        .expect("mpirun (OpenMPI) on the PATH: scripts/test installs it");
    let output = finish(
        child,
        limit,
        &format!("meshfree {args:?} on {ranks:?} ranks"),
    );
    let log = format!(
        "{}{}",
        String::from_utf8_lossy(&output.stdout),
        String::from_utf8_lossy(&output.stderr)
    );
    (output.status.success(), log)
}

/// The rows of a probes.csv: time and values.
fn rows(path: &Path) -> Vec<Vec<f64>> {
    let text = std::fs::read_to_string(path).unwrap();
    text.lines()
        .skip(1)
        .map(|l| l.split(',').map(|v| v.parse().unwrap()).collect())
        .collect()
}

/// Largest difference between two probe files with the same rows, over the columns of lengths
/// (and time), and over the force and pressure columns (`_N`, `_Pa`) relative to the largest
/// value of each in the first.
fn largest_row_difference(a: &Path, b: &Path) -> (f64, f64) {
    let header: Vec<String> = std::fs::read_to_string(a)
        .unwrap()
        .lines()
        .next()
        .unwrap()
        .split(',')
        .map(String::from)
        .collect();
    let (a, b) = (rows(a), rows(b));
    assert_eq!(a.len(), b.len(), "the same rows");
    let (mut length, mut force) = (0.0_f64, 0.0_f64);
    for (k, name) in header.iter().enumerate() {
        let scale = a.iter().map(|r| r[k].abs()).fold(0.0, f64::max);
        let d = a
            .iter()
            .zip(&b)
            .map(|(x, y)| (x[k] - y[k]).abs())
            .fold(0.0, f64::max);
        if name.ends_with("_N") || name.ends_with("_Pa") {
            force = force.max(d / scale.max(1e-300));
        } else {
            length = length.max(d);
        }
    }
    (length, force)
}

fn summary(dir: &Path) -> serde_json::Value {
    serde_json::from_str(&std::fs::read_to_string(dir.join("summary.json")).unwrap()).unwrap()
}

/// The probe rows of a decomposed run are those of one process: MPS on 3 ranks, SPH (mDBC, the
/// scene's walls) on 2 with the force probes and on 3 without, the column let go by a rising
/// gate (an imposed motion: its walls are replicated on every SPH rank and re-sorted as they
/// move, and owned, migrated and ghosted by id on the MPS ranks). MPS's probes and SPH's
/// without forces are read across the ranks (each over its own particles, the parts combined);
/// SPH's force probe has rank 0 gather the particles. Tolerance 1e-5 m (a quarter of a
/// thousandth of dp) on the front and the gauge: the sums run in another order than in one
/// process, so a row may differ by rounding, which the gauge's search for the surface can turn
/// into a few units of the CSV's seventh digit; a lost or doubled particle moves the front by
/// centimetres. Measured 2026-12-24: MPS equal to the seventh digit, SPH 2e-6 m.
///
/// The forces on the tank's left wall and floor and the pressure sensors within 0.2 % of their
/// largest value: a wall force sums pressures, which the equation of state makes stiff (δp =
/// c0² δρ), so positions that differ by rounding (2e-6 m) move it by up to 0.1 % (SPH mDBC:
/// 17.8 N of 19.5 kN on the left wall, 9.7 N on the floor). Rank 0 reads which walls may pull
/// from the ranks that own them; read from its own idle copies (or every wall pulling) the
/// floor was 58 N (0.3 %) off.
#[test]
fn a_scene_on_two_and_three_ranks_writes_the_rows_of_one_process() {
    let dir = fresh_dir("rows");
    let with_forces = scene_file(&dir, None, true);
    let without_forces = scene_file_with(&dir, None, true, false);
    for (method, ranks, t_end, boundary, scene) in [
        ("mps", 3, "0.2", "mdbc", &with_forces),
        ("sph", 2, "0.1", "mdbc", &with_forces),
        ("sph", 3, "0.1", "mdbc", &without_forces),
    ] {
        let scene = scene.to_str().unwrap();
        let one = dir.join(format!("{method}-one-{ranks}"));
        let many = dir.join(format!("{method}-{ranks}"));
        let args = |out: &Path| {
            [
                "run",
                scene,
                "--method",
                method,
                "--dp",
                "0.04",
                "--t-end",
                t_end,
                "--boundary",
                boundary,
                "--quiet",
                "--out",
            ]
            .map(String::from)
            .into_iter()
            .chain([out.display().to_string()])
            .collect::<Vec<_>>()
        };
        let run = |ranks: Option<usize>, out: &Path| {
            let args = args(out);
            let args: Vec<&str> = args.iter().map(String::as_str).collect();
            let (ok, log) = meshfree(ranks, &args, Duration::from_secs(300));
            assert!(ok, "{method} on {ranks:?} ranks:\n{log}");
            log
        };
        run(None, &one);
        let log = run(Some(ranks), &many);
        // Rank 0 alone reports.
        assert_eq!(log.matches("particle-steps/s").count(), 1, "{log}");
        let (difference, force) =
            largest_row_difference(&one.join("probes.csv"), &many.join("probes.csv"));
        println!(
            "{method} on {ranks} ranks: rows within {difference:e} m, forces and pressures \
             within {force:e}"
        );
        assert!(difference <= 1e-5, "{method}: rows differ by {difference}");
        assert!(
            force <= 2e-3,
            "{method}: forces or pressures differ by {force} of their largest"
        );
        let (a, b) = (summary(&one), summary(&many));
        for key in ["particles", "fluid_particles", "escaped", "steps"] {
            assert_eq!(a[key], b[key], "{method}: {key}");
        }
        assert_eq!(b["ranks"], ranks);
        assert_eq!(b["status"], "completed");
        assert!(many.join("front.png").exists(), "rank 0 plots");
    }
    // What is not decomposed is refused by name on every rank, before anything runs.
    let refused = dir.join("gpu");
    let (ok, log) = meshfree(
        Some(2),
        &[
            "run",
            with_forces.to_str().unwrap(),
            "--backend",
            "gpu",
            "--out",
            refused.to_str().unwrap(),
        ],
        Duration::from_secs(60),
    );
    assert!(!ok);
    assert!(
        log.contains("a run over MPI ranks runs on the CPU"),
        "{log}"
    );
    assert!(!refused.join("summary.json").exists());
}

/// A checkpointed run resumed on its rank count ends as the straight run (the same bytes of
/// probes.csv; the gate's walls, migrated by id, resume where their motion has them); its
/// snapshots are one VTU piece a rank joined by a PVTU file, the pieces
/// holding every particle once; another rank count, or one process, is refused by name.
#[test]
fn a_decomposed_run_resumes_to_the_same_bytes_and_writes_pieces() {
    let dir = fresh_dir("resume");
    let scene = scene_file(&dir, Some(0.05), true);
    let scene = scene.to_str().unwrap();
    let (straight, part) = (dir.join("straight"), dir.join("part"));
    let limit = Duration::from_secs(120);
    let base = ["run", scene, "--method", "mps", "--dp", "0.04", "--quiet"];
    fn with<'a>(base: &[&'a str], extra: &[&'a str]) -> Vec<&'a str> {
        base.iter().chain(extra).copied().collect()
    }
    let (ok, log) = meshfree(
        Some(2),
        &with(
            &base,
            &["--t-end", "0.2", "--out", straight.to_str().unwrap()],
        ),
        limit,
    );
    assert!(ok, "{log}");
    let (ok, log) = meshfree(
        Some(2),
        &with(
            &base,
            &[
                "--t-end",
                "0.1",
                "--checkpoint-interval",
                "0.05",
                "--out",
                part.to_str().unwrap(),
            ],
        ),
        limit,
    );
    assert!(ok, "{log}");
    // (At most one checkpoint a wall second: this short run wrote the first set only.)
    for name in [
        "checkpoint.state",
        "checkpoint.rank0-of-2.0.state",
        "checkpoint.rank1-of-2.0.state",
    ] {
        assert!(part.join(name).exists(), "{name}");
    }
    let (ok, log) = meshfree(
        Some(3),
        &["resume", part.to_str().unwrap(), "--t-end", "0.2"],
        limit,
    );
    assert!(!ok);
    assert!(
        log.contains("written by 2 MPI ranks, 3 are running"),
        "{log}"
    );
    let (ok, log) = meshfree(
        None,
        &["resume", part.to_str().unwrap(), "--t-end", "0.2"],
        limit,
    );
    assert!(!ok);
    assert!(
        log.contains("resume it with `mpirun -np 2 meshfree resume"),
        "{log}"
    );
    let (ok, log) = meshfree(
        Some(2),
        &[
            "resume",
            part.to_str().unwrap(),
            "--t-end",
            "0.2",
            "--quiet",
        ],
        limit,
    );
    assert!(ok, "{log}");
    assert_eq!(
        std::fs::read(straight.join("probes.csv")).unwrap(),
        std::fs::read(part.join("probes.csv")).unwrap(),
        "the resumed run's rows are the straight run's"
    );
    // Snapshots: a PVTU per frame naming both pieces, the PVD listing the PVTU files.
    let particles = summary(&straight)["particles"].as_u64().unwrap();
    let pvd = std::fs::read_to_string(part.join("snapshots.pvd")).unwrap();
    assert_eq!(pvd.matches(".pvtu\"").count(), 5, "{pvd}");
    for frame in 0..5 {
        let pvtu = std::fs::read_to_string(part.join(format!("snapshot_{frame:05}.pvtu"))).unwrap();
        let mut points = 0;
        for rank in 0..2 {
            let piece = format!("snapshot_{frame:05}_{rank}.vtu");
            assert!(pvtu.contains(&format!("Source=\"{piece}\"")), "{pvtu}");
            let head = std::fs::read(part.join(&piece)).unwrap();
            let head = String::from_utf8_lossy(&head[..600]).into_owned();
            let n = head.split("NumberOfPoints=\"").nth(1).unwrap();
            points += n[..n.find('"').unwrap()].parse::<u64>().unwrap();
        }
        assert_eq!(
            points, particles,
            "frame {frame}: every particle in one piece"
        );
    }
}

/// One rank killed (SIGKILL) while the run writes checkpoints: mpirun ends the others within
/// seconds (never a hang), and `mpirun -np 2 meshfree resume` goes on from the last complete
/// checkpoint to the rows of the uninterrupted run.
#[test]
fn a_killed_rank_stops_the_run_and_resume_ends_as_the_straight_run() {
    let dir = fresh_dir("kill");
    let scene = scene_file(&dir, None, false);
    let scene = scene.to_str().unwrap();
    let (straight, killed) = (dir.join("straight"), dir.join("killed"));
    let args = |out: &Path| {
        vec![
            "run".to_string(),
            scene.into(),
            "--method".into(),
            "mps".into(),
            "--dp".into(),
            "0.02".into(),
            "--t-end".into(),
            "0.15".into(),
            "--checkpoint-interval".into(),
            "0.02".into(),
            "--quiet".into(),
            "--out".into(),
            out.display().to_string(),
        ]
    };
    let limit = Duration::from_secs(300);
    let run_args = args(&straight);
    let run_args: Vec<&str> = run_args.iter().map(String::as_str).collect();
    let (ok, log) = meshfree(Some(2), &run_args, limit);
    assert!(ok, "{log}");
    let kill_args = args(&killed);
    let kill_args: Vec<&str> = kill_args.iter().map(String::as_str).collect();
    let job = crate::launch::one_job();
    let child = command(Some(2), &kill_args).spawn().unwrap();
    // The run's second complete checkpoint, then one rank (the newest process running the
    // binary on this folder) killed.
    let started = Instant::now();
    let checkpoint = killed.join("checkpoint.state");
    let mut seen = None;
    loop {
        if let Ok(modified) = std::fs::metadata(&checkpoint).and_then(|m| m.modified()) {
            if seen.is_some_and(|s| s != modified) {
                break;
            }
            seen = Some(modified);
        }
        assert!(started.elapsed() < limit, "no second checkpoint");
        std::thread::sleep(Duration::from_millis(20));
    }
    let pids = Command::new("pgrep")
        .args(["-n", "-f", killed.to_str().unwrap()])
        .output()
        .unwrap();
    let pid = String::from_utf8_lossy(&pids.stdout).trim().to_string();
    assert!(!pid.is_empty(), "a rank to kill");
    let killed_at = Instant::now();
    assert!(Command::new("kill")
        .args(["-9", &pid])
        .status()
        .unwrap()
        .success());
    let output = finish(
        child,
        Duration::from_secs(60),
        "the ranks after one was killed",
    );
    drop(job);
    let ended_in = killed_at.elapsed();
    // mpirun may return before the system has reaped the rank it killed, whose lock names
    // it: wait until no process runs on the folder.
    while Command::new("pgrep")
        .args(["-f", killed.to_str().unwrap()])
        .status()
        .unwrap()
        .success()
    {
        assert!(
            killed_at.elapsed() < Duration::from_secs(60),
            "a rank outlived mpirun"
        );
        std::thread::sleep(Duration::from_millis(50));
    }
    assert!(!output.status.success());
    assert!(
        ended_in < Duration::from_secs(30),
        "ended {ended_in:?} after the kill"
    );
    assert!(summary(&straight)["simulated_time_s"].as_f64().unwrap() >= 0.15);
    let (ok, log) = meshfree(
        Some(2),
        &["resume", killed.to_str().unwrap(), "--quiet"],
        limit,
    );
    assert!(ok, "{log}");
    let difference =
        largest_row_difference(&straight.join("probes.csv"), &killed.join("probes.csv"));
    assert_eq!(
        difference,
        (0.0, 0.0),
        "the resumed rows are the straight run's"
    );
    println!("the other rank ended {ended_in:?} after the kill");
}
