//! Runs that survive (docs/reliability.md): a corpus of bad scenes and arguments, each refused
//! with an error naming the field, by the real `meshfree` command in a child process under a
//! timeout and a memory limit; SIGINT and SIGTERM on a running child; two runs on one folder;
//! write errors (a file-size limit); checkpoint → SIGKILL → resume equal to the uninterrupted
//! run, bit for bit, for SPH and MPS; and the hostile cases of issue 34 (links at output
//! paths, damaged and foreign checkpoints, stops under `timeout`, checkpoints off the sample
//! grid and at signals, absurd checkpoint intervals, flags over the file, non-UTF-8 paths).

use crate::common;

use std::io::Read;
use std::path::{Path, PathBuf};
use std::process::{Child, Command, Output, Stdio};
use std::time::{Duration, Instant};

const BINARY: &str = env!("CARGO_BIN_EXE_meshfree");
/// No corpus case may take longer (a refusal takes milliseconds; the slowest accepted case,
/// a 0.1 s run at dp 0.1, about two seconds on one core).
const TIMEOUT: Duration = Duration::from_secs(60);
/// Virtual memory of each corpus child, KiB: the runs refused for memory must be refused
/// below it, not abort inside it.
const MEMORY_LIMIT_KB: u64 = 4_000_000;

fn temp_dir(name: &str) -> PathBuf {
    let dir = std::env::temp_dir().join(format!("meshfree-survival-{}-{name}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).unwrap();
    dir
}

/// The Kleefsman scene at dp 0.1 m for 0.1 s (5,440 particles), as TOML text that can live in
/// any folder (its comparison data named by absolute path).
fn base_scene() -> String {
    let path = Path::new(env!("CARGO_MANIFEST_DIR")).join("scenes/kleefsman.toml");
    std::fs::read_to_string(path)
        .unwrap()
        .replace("dp = 0.05", "dp = 0.1")
        .replace("t_end = 6.0", "t_end = 0.1")
        .replace(
            "\"../data/",
            &format!("\"{}/data/", env!("CARGO_MANIFEST_DIR")),
        )
}

/// Runs the command with a memory limit (through the shell's `ulimit -v`) and waits at most
/// [`TIMEOUT`], killing it past that.
fn run_limited(args: &[&str], cwd: &Path) -> (Output, Duration) {
    let mut command = Command::new("sh");
    command
        .arg("-c")
        .arg(format!("ulimit -v {MEMORY_LIMIT_KB}; exec \"$0\" \"$@\""))
        .arg(BINARY)
        .args(args)
        .current_dir(cwd)
        .stdout(Stdio::piped())
        .stderr(Stdio::piped());
    let started = Instant::now();
    let child = command.spawn().unwrap();
    let output = wait_with_timeout(child, TIMEOUT);
    (output, started.elapsed())
}

fn wait_with_timeout(mut child: Child, timeout: Duration) -> Output {
    let started = Instant::now();
    loop {
        if let Some(status) = child.try_wait().unwrap() {
            let mut stdout = Vec::new();
            let mut stderr = Vec::new();
            child
                .stdout
                .take()
                .unwrap()
                .read_to_end(&mut stdout)
                .unwrap();
            child
                .stderr
                .take()
                .unwrap()
                .read_to_end(&mut stderr)
                .unwrap();
            return Output {
                status,
                stdout,
                stderr,
            };
        }
        if started.elapsed() > timeout {
            let _ = child.kill();
            panic!("hung: still running after {timeout:?}");
        }
        std::thread::sleep(Duration::from_millis(10));
    }
}

/// One bad input: the scene text (from [`base_scene`]), the extra arguments and what the error
/// must name.
struct Case {
    what: &'static str,
    scene: String,
    args: Vec<&'static str>,
    names: &'static str,
}

fn case(what: &'static str, scene: String, args: &[&'static str], names: &'static str) -> Case {
    Case {
        what,
        scene,
        args: args.to_vec(),
        names,
    }
}

fn edited(from: &str, to: &str) -> String {
    let base = base_scene();
    assert!(base.contains(from), "`{from}` not in the scene");
    base.replacen(from, to, 1)
}

fn with_sph(line: &str) -> String {
    edited("[sph]\n", &format!("[sph]\n{line}\n"))
}

fn with_mps(line: &str) -> String {
    edited("[mps]\n", &format!("[mps]\n{line}\n"))
}

fn with_output(line: &str) -> String {
    edited(
        "[output]\nprobe_interval = 0.001\n",
        &format!("[output]\n{line}\n"),
    )
}

fn corpus() -> Vec<Case> {
    let base = base_scene;
    vec![
        // Resources: refused before allocating.
        case("dp 1e-4", base(), &["--dp", "1e-4"], "limits.max_particles"),
        case(
            "h/dp 2000",
            with_sph("h_over_dp = 2000"),
            &[],
            "sph.h_over_dp",
        ),
        case(
            "h/dp 0.1",
            with_sph("h_over_dp = 0.1"),
            &[],
            "sph.h_over_dp",
        ),
        case(
            "a 1e9 m tank",
            edited("max = [3.22, 1.0, 1.0]", "max = [1e9, 1.0, 1.0]"),
            &[],
            "limits.",
        ),
        case(
            "a particle limit",
            base() + "\n[limits]\nmax_particles = 1000\n",
            &[],
            "limits.max_particles",
        ),
        case(
            "a memory limit",
            base() + "\n[limits]\nmax_memory_gb = 0.001\n",
            &[],
            "limits.max_memory_gb",
        ),
        case(
            "a negative limit",
            base() + "\n[limits]\nmax_snapshots = -1\n",
            &[],
            "limits.max_snapshots",
        ),
        // Hangs: intervals far below the time step.
        case(
            "probe interval 1e-300",
            with_output("probe_interval = 1e-300"),
            &[],
            "output.probe_interval",
        ),
        case(
            "probe interval 1e-12",
            with_output("probe_interval = 1e-12"),
            &[],
            "output.probe_interval",
        ),
        case(
            "snapshot interval 1e-300",
            with_output("probe_interval = 0.001\nsnapshot_interval = 1e-300"),
            &[],
            "output.snapshot_interval",
        ),
        case(
            "checkpoint interval 0",
            with_output("probe_interval = 0.001\ncheckpoint_interval = 0.0"),
            &[],
            "output.checkpoint_interval",
        ),
        case(
            "checkpoint interval -1 on the command line",
            base(),
            &["--checkpoint-interval", "-1"],
            "output.checkpoint_interval",
        ),
        // Silently wrong scenes.
        case(
            "a 4-value point",
            edited(
                "gravity = [0.0, 0.0, -9.81]",
                "gravity = [0.0, 0.0, -9.81, 1.0]",
            ),
            &[],
            "found 4",
        ),
        case(
            "a 2-value point",
            edited("max = [3.22, 1.0, 1.0]", "max = [3.22, 1.0]"),
            &[],
            "found 2",
        ),
        case(
            "a solid outside the tank",
            edited(
                "min = [0.6635, 0.2955, 0.0]\nmax = [0.8245, 0.6985, 0.161]",
                "min = [4.0, 0.2955, 0.0]\nmax = [4.2, 0.6985, 0.161]",
            ),
            &[],
            "solid[0].shape",
        ),
        case("dp 1", base(), &["--dp", "1"], "fluid_block[0].shape"),
        case("dp 0.6", base(), &["--dp", "0.6"], "fluid_block[0].shape"),
        case("dp 0.3", base(), &["--dp", "0.3"], "fluid_block[0].shape"),
        // Outputs outside their folder.
        case(
            "an absolute name",
            edited("name = \"kleefsman\"", "name = \"/tmp/abs\""),
            &[],
            "`name`",
        ),
        case(
            "a parent name",
            edited("name = \"kleefsman\"", "name = \"../../x\""),
            &[],
            "`name`",
        ),
        case(
            "a newline in the name",
            edited("name = \"kleefsman\"", "name = \"a\\nb\""),
            &[],
            "`name`",
        ),
        case(
            "a hidden name",
            edited("name = \"kleefsman\"", "name = \".x\""),
            &[],
            "`name`",
        ),
        case("--out \"\"", base(), &["--out", ""], "--out"),
        // The file's own empty folder, with no --out over it (the corpus gives every other
        // case an --out, which applies before the file is checked).
        case(
            "dir = \"\"",
            with_output("probe_interval = 0.001\ndir = \"\""),
            &["--out-from-file"],
            "output.dir",
        ),
        // Messages that name the user's field.
        case(
            "gravity 0",
            edited("gravity = [0.0, 0.0, -9.81]", "gravity = [0.0, 0.0, 0.0]"),
            &[],
            "fluid.gravity",
        ),
        case(
            "coef_sound 0",
            with_sph("coef_sound = 0.0"),
            &[],
            "sph.coef_sound",
        ),
        case("cfl 5", with_sph("cfl = 5.0"), &[], "sph.cfl"),
        case("alpha -1", with_sph("alpha = -1.0"), &[], "sph.alpha"),
        case("delta 5", with_sph("delta = 5.0"), &[], "sph.delta"),
        case(
            "r_e 10",
            with_mps("re_over_l0 = 10.0"),
            &[],
            "mps.re_over_l0",
        ),
        case(
            "tolerance 2",
            with_mps("tolerance = 2.0"),
            &[],
            "mps.tolerance",
        ),
        case(
            "relaxation 3",
            with_mps("relaxation = 3.0"),
            &[],
            "mps.relaxation",
        ),
        case("max_dt 0", with_mps("max_dt = 0.0"), &[], "mps.max_dt"),
        case("an unknown key", with_sph("alpah = 0.01"), &[], "alpah"),
        case("a wrong type", with_sph("alpha = \"big\""), &[], "alpha"),
        case("dp nan", base(), &["--dp", "nan"], "dp"),
        case("dp inf", base(), &["--dp", "inf"], "dp"),
        case("dp -0.1", base(), &["--dp", "-0.1"], "dp"),
        case("t_end 0", base(), &["--t-end", "0"], "t_end"),
        case("a method", base(), &["--method", "fem"], "method"),
        case("a backend", base(), &["--backend", "tpu"], "backend"),
        case(
            "a boundary",
            base(),
            &["--boundary", "soft"],
            "sph.boundary",
        ),
        case("guards", base(), &["--guards", "maybe"], "guards"),
        case("a missing value", base(), &["--dp"], "--dp"),
        case("an unknown flag", base(), &["--fast", "yes"], "--fast"),
        case(
            "a probe outside",
            edited("x = 0.496", "x = 99.0"),
            &[],
            "probe[0]",
        ),
        case(
            "a comparison of no probe",
            edited("probe = \"H2\"", "probe = \"H9\""),
            &[],
            "output.compare[0].probe",
        ),
    ]
}

#[test]
fn every_bad_input_is_refused_with_its_field_without_panic_hang_or_abort() {
    let dir = temp_dir("corpus");
    let cases = corpus();
    let mut slowest = Duration::ZERO;
    for (k, c) in cases.iter().enumerate() {
        let path = dir.join(format!("case{k}.toml"));
        std::fs::write(&path, &c.scene).unwrap();
        let out = dir.join(format!("out{k}"));
        let mut args = vec!["run", path.to_str().unwrap()];
        let has_out = c.args.contains(&"--out");
        let out_from_file = c.args.contains(&"--out-from-file");
        args.extend(c.args.iter().filter(|&&a| a != "--out-from-file"));
        if !has_out && !out_from_file {
            args.extend(["--out", out.to_str().unwrap()]);
        }
        args.push("--quiet");
        let (output, took) = run_limited(&args, Path::new(env!("CARGO_MANIFEST_DIR")));
        slowest = slowest.max(took);
        let stderr = String::from_utf8_lossy(&output.stderr);
        assert!(
            !output.status.success(),
            "case `{}` ran: {}",
            c.what,
            String::from_utf8_lossy(&output.stdout)
        );
        assert_eq!(
            output.status.code(),
            Some(1),
            "case `{}`: killed or aborted ({:?}): {stderr}",
            c.what,
            output.status
        );
        assert!(
            !stderr.contains("panicked") && !stderr.contains("memory allocation"),
            "case `{}`: {stderr}",
            c.what
        );
        assert!(
            stderr.contains(c.names),
            "case `{}`: the error does not name `{}`: {stderr}",
            c.what,
            c.names
        );
        // A refused run never claims outputs.
        assert!(
            !stderr.contains("files written before the failure"),
            "case `{}`: {stderr}",
            c.what
        );
        assert!(
            !Path::new("/tmp/abs").exists(),
            "case `{}` wrote outside its folder",
            c.what
        );
    }
    println!(
        "{} bad inputs refused; slowest {:.2} s",
        cases.len(),
        slowest.as_secs_f64()
    );
}

#[test]
fn coarse_water_runs_with_a_warning_kept_in_the_summary() {
    // dp 0.2 on the 0.55 m column: 2.75 spacings, a coarse test's choice, not an error.
    let dir = temp_dir("coarse");
    let scene = write_scene(&dir, &base_scene());
    let out = dir.join("out");
    let output = wait_with_timeout(
        start(&scene, &out, &["--dp", "0.2", "--t-end", "0.01"]),
        TIMEOUT,
    );
    assert!(output.status.success());
    assert!(String::from_utf8_lossy(&output.stderr).contains("warning: fluid_block[0].shape"));
    let warnings = summary(&out)["scene_warnings"].clone();
    assert!(
        warnings[0].as_str().unwrap().contains("2.75 spacings"),
        "{warnings}"
    );
}

/// A build without `mpi` cannot decompose a scene (with it, `tests/mpi/scene.rs` runs one).
#[cfg(not(feature = "mpi"))]
#[test]
fn started_as_one_of_several_mpi_ranks_it_refuses_by_name() {
    // What mpirun -np 2 sets for each rank (OpenMPI); a one-rank job runs as usual.
    let output = Command::new(BINARY)
        .args(["--help"])
        .env("OMPI_COMM_WORLD_SIZE", "2")
        .output()
        .unwrap();
    assert!(!output.status.success());
    let message = String::from_utf8_lossy(&output.stderr);
    assert!(
        message.contains("one of 2 MPI ranks (OMPI_COMM_WORLD_SIZE = 2)"),
        "{message}"
    );
    assert!(message.contains("--features scene,mpi"), "{message}");
    let one = Command::new(BINARY)
        .args(["--help"])
        .env("OMPI_COMM_WORLD_SIZE", "1")
        .output()
        .unwrap();
    assert!(one.status.success());
}

#[test]
fn help_prints_usage_and_succeeds() {
    for args in [
        &["--help"][..],
        &["-h"],
        &["run", "--help"],
        &["resume", "-h"],
    ] {
        let output = Command::new(BINARY).args(args).output().unwrap();
        assert!(output.status.success(), "{args:?}");
        assert!(String::from_utf8_lossy(&output.stdout).contains("usage:"));
    }
}

fn write_scene(dir: &Path, text: &str) -> PathBuf {
    let path = dir.join("scene.toml");
    std::fs::write(&path, text).unwrap();
    path
}

fn start(scene: &Path, out: &Path, extra: &[&str]) -> Child {
    start_command(Command::new(BINARY), scene, out, extra)
}

/// `PROGRAM run SCENE --quiet --out OUT EXTRA…` from the crate's folder, output piped.
fn start_command(mut program: Command, scene: &Path, out: &Path, extra: &[&str]) -> Child {
    program
        .args(["run", scene.to_str().unwrap(), "--quiet", "--out"])
        .arg(out)
        .args(extra)
        .current_dir(env!("CARGO_MANIFEST_DIR"))
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap()
}

fn wait_for(what: &str, ready: impl Fn() -> bool) {
    let started = Instant::now();
    while !ready() {
        assert!(started.elapsed() < TIMEOUT, "waited too long for {what}");
        std::thread::sleep(Duration::from_millis(20));
    }
}

/// Sends SIG`signal` to the child through the shell's `kill` builtin (no `kill` binary or
/// libc binding needed).
fn signal_child(child: &Child, signal: &str) {
    let status = Command::new("sh")
        .arg("-c")
        .arg(format!("kill -{signal} {}", child.id()))
        .status()
        .unwrap();
    assert!(status.success(), "kill -{signal}");
}

fn csv_rows(path: &Path) -> usize {
    std::fs::read_to_string(path)
        .map(|t| t.lines().count().saturating_sub(1))
        .unwrap_or(0)
}

/// Every row has the header's column count and parses; returns the last row's time.
fn check_csv(path: &Path) -> (usize, f64) {
    let text = std::fs::read_to_string(path).unwrap();
    let mut lines = text.lines();
    let columns = lines.next().unwrap().split(',').count();
    let mut last = f64::NAN;
    let mut rows = 0;
    for line in lines {
        let fields: Vec<f64> = line
            .split(',')
            .map(|f| {
                f.parse()
                    .unwrap_or_else(|_| panic!("bad field in `{line}`"))
            })
            .collect();
        assert_eq!(fields.len(), columns, "row `{line}`");
        last = fields[0];
        rows += 1;
    }
    assert!(text.ends_with('\n') && !text.contains('\0'));
    (rows, last)
}

fn summary(dir: &Path) -> serde_json::Value {
    let text = std::fs::read_to_string(dir.join("summary.json")).unwrap();
    serde_json::from_str(&text).unwrap()
}

#[test]
fn sigint_and_sigterm_keep_every_row_and_the_summary() {
    let dir = temp_dir("signals");
    let scene = write_scene(&dir, &edited("t_end = 0.1", "t_end = 30.0"));
    for signal in ["INT", "TERM"] {
        let out = dir.join(signal);
        let child = start(&scene, &out, &[]);
        // The first 100 rows are flushed after 0.1 s of simulated time.
        wait_for("rows", || csv_rows(&out.join("probes.csv")) >= 100);
        signal_child(&child, signal);
        let output = wait_with_timeout(child, TIMEOUT);
        assert_eq!(output.status.code(), Some(130), "SIG{signal}");
        let s = summary(&out);
        assert_eq!(s["status"], "interrupted", "SIG{signal}");
        let (rows, last) = check_csv(&out.join("probes.csv"));
        let reached = s["simulated_time_s"].as_f64().unwrap();
        // Every row up to the stop is there: one per millisecond reached.
        assert_eq!(rows, (reached / 1e-3).floor() as usize + 1, "SIG{signal}");
        assert!(last <= reached && reached - last < 1.5e-3);
        assert!(!out.join(".lock").exists());
        println!("SIG{signal}: {rows} rows to t = {reached:.4} s");
    }
}

#[test]
fn a_second_run_on_a_folder_in_use_is_refused() {
    let dir = temp_dir("concurrent");
    let scene = write_scene(&dir, &edited("t_end = 0.1", "t_end = 30.0"));
    let out = dir.join("out");
    let first = start(&scene, &out, &[]);
    wait_for("the lock", || out.join(".lock").exists());
    let second = Command::new(BINARY)
        .args(["run", scene.to_str().unwrap(), "--quiet", "--out"])
        .arg(&out)
        .current_dir(env!("CARGO_MANIFEST_DIR"))
        .output()
        .unwrap();
    let message = String::from_utf8_lossy(&second.stderr);
    assert_eq!(second.status.code(), Some(1), "{message}");
    assert!(
        message.contains(&format!("pid {}", first.id())),
        "{message}"
    );
    signal_child(&first, "TERM");
    let output = wait_with_timeout(first, TIMEOUT);
    assert_eq!(output.status.code(), Some(130));
    check_csv(&out.join("probes.csv"));
    // A lock whose process is gone is taken over.
    std::fs::write(out.join(".lock"), "4000000000").unwrap();
    let third = wait_with_timeout(start(&scene, &out, &["--t-end", "0.01"]), TIMEOUT);
    assert!(
        third.status.success(),
        "{}",
        String::from_utf8_lossy(&third.stderr)
    );
}

/// Starts the command under a file-size limit of `kib` KiB with SIGXFSZ ignored (an ignored
/// signal stays ignored across `exec`): a write past the limit fails with EFBIG, as on a full
/// disk, instead of killing the process.
fn start_with_file_limit(scene: &Path, out: &Path, kib: u64) -> Child {
    let mut shell = Command::new("sh");
    shell
        .arg("-c")
        .arg(format!("trap '' XFSZ; ulimit -f {kib}; exec \"$0\" \"$@\""))
        .arg(BINARY);
    start_command(shell, scene, out, &["--t-end", "0.5"])
}

#[test]
fn write_errors_are_reported_and_the_summary_kept() {
    let dir = temp_dir("full");
    let scene = write_scene(&dir, &base_scene());
    // 0.5 s of rows are 116 KiB; the limit, 64 blocks, is 32 KiB (dash's 512-byte blocks) or
    // 64 KiB (bash's 1 KiB), and summary.json 8 KiB: the rows fail, the run stops, says why,
    // and keeps its summary.
    let out = dir.join("rows");
    let output = wait_with_timeout(start_with_file_limit(&scene, &out, 64), TIMEOUT);
    let message = String::from_utf8_lossy(&output.stderr);
    assert_eq!(output.status.code(), Some(1), "{message}");
    assert!(message.contains("probes.csv"), "{message}");
    let s = summary(&out);
    assert!(s["status"].as_str().unwrap().starts_with("failed"));
    assert!(!s["write_errors"].as_array().unwrap().is_empty());
    check_csv(&out.join("probes.csv"));
    // A plot that cannot be written (a folder where H2.png goes): the simulation still says
    // it completed.
    let out = dir.join("plot");
    std::fs::create_dir_all(out.join("H2.png")).unwrap();
    let output = wait_with_timeout(start(&scene, &out, &[]), TIMEOUT);
    let message = String::from_utf8_lossy(&output.stderr);
    assert_eq!(output.status.code(), Some(1), "{message}");
    assert!(message.contains("completed"), "{message}");
    let s = summary(&out);
    assert_eq!(s["status"], "completed");
    let errors = s["write_errors"].as_array().unwrap();
    assert_eq!(errors.len(), 1, "{errors:?}");
    assert!(errors[0].as_str().unwrap().contains("H2.png"));
    check_csv(&out.join("probes.csv"));
}

/// Links at every output path (the probe file, a snapshot, a plot, the summary) point to a file
/// outside the folder: the run replaces each link with its own file and the file outside keeps
/// its bytes; a link at the lock refuses the run, writing nothing through it.
#[test]
fn outputs_never_write_through_a_link() {
    let dir = temp_dir("links");
    let victim = dir.join("victim.txt");
    std::fs::write(&victim, "keep me\n").unwrap();
    let out = dir.join("out");
    std::fs::create_dir_all(&out).unwrap();
    let names = ["probes.csv", "snapshot_00000.vtu", "H2.png", "summary.json"];
    for name in names {
        std::os::unix::fs::symlink(&victim, out.join(name)).unwrap();
    }
    let with_snapshots = write_scene(
        &dir,
        &edited(
            "[output]\nprobe_interval = 0.001\n",
            "[output]\nprobe_interval = 0.001\nsnapshot_interval = 0.005\n",
        ),
    );
    let output = wait_with_timeout(start(&with_snapshots, &out, &["--t-end", "0.01"]), TIMEOUT);
    assert!(
        output.status.success(),
        "{}",
        String::from_utf8_lossy(&output.stderr)
    );
    assert_eq!(std::fs::read_to_string(&victim).unwrap(), "keep me\n");
    for name in names {
        let meta = std::fs::symlink_metadata(out.join(name)).unwrap();
        assert!(meta.file_type().is_file(), "{name} is still a link");
    }
    check_csv(&out.join("probes.csv"));
    // The lock.
    let locked = dir.join("locked");
    std::fs::create_dir_all(&locked).unwrap();
    std::os::unix::fs::symlink(&victim, locked.join(".lock")).unwrap();
    let output = wait_with_timeout(
        start(&with_snapshots, &locked, &["--t-end", "0.01"]),
        TIMEOUT,
    );
    assert_eq!(output.status.code(), Some(1));
    assert_eq!(std::fs::read_to_string(&victim).unwrap(), "keep me\n");
}

/// SPH's last step is shortened to land on t_end; MPS's is not (a short step changes its
/// pressure): it ends less than one step past t_end, and no row is written past t_end.
#[test]
fn the_last_step_lands_on_t_end() {
    let dir = temp_dir("t_end");
    let scene = write_scene(&dir, &base_scene());
    for (method, t_end) in [("sph", "1e-300"), ("sph", "0.0123"), ("mps", "0.0123")] {
        let out = dir.join(format!("{method}{t_end}"));
        let output = wait_with_timeout(
            start(&scene, &out, &["--method", method, "--t-end", t_end]),
            TIMEOUT,
        );
        assert!(output.status.success(), "{method} {t_end}");
        let s = summary(&out);
        let reached = s["simulated_time_s"].as_f64().unwrap();
        let t_end: f64 = t_end.parse().unwrap();
        if method == "sph" {
            assert_eq!(reached, t_end, "{method}");
        } else {
            let steps = s["steps"].as_f64().unwrap();
            assert!(
                reached >= t_end && reached - t_end < reached / steps * 3.0,
                "{reached}"
            );
            let (_, last) = check_csv(&out.join("probes.csv"));
            assert!(last <= t_end + 1e-9, "a row at {last} s, past t_end");
        }
    }
}

/// Runs to the end with checkpoints; runs again, kills the second run with SIGKILL once it
/// has written a checkpoint, resumes it: the probes must be the same bytes.
fn checkpoint_kill_resume(method: &str) {
    let dir = temp_dir(&format!("resume_{method}"));
    let scene = write_scene(&dir, &base_scene());
    let args = ["--method", method, "--checkpoint-interval", "0.03"];
    let whole = dir.join("whole");
    let done = wait_with_timeout(start(&scene, &whole, &args), TIMEOUT);
    assert!(done.status.success());
    let killed = dir.join("killed");
    let child = start(&scene, &killed, &args);
    common::kill_at_checkpoint_and_resume(BINARY, child, &killed, TIMEOUT);
    let a = std::fs::read(whole.join("probes.csv")).unwrap();
    let b = std::fs::read(killed.join("probes.csv")).unwrap();
    // SPH samples every millisecond; MPS, whose steps are longer, at every step.
    assert!(csv_rows(&whole.join("probes.csv")) > 10);
    assert!(
        a == b,
        "{method}: the resumed probes differ from the uninterrupted run's"
    );
    let (s, t) = (summary(&whole), summary(&killed));
    assert_eq!(s["steps"], t["steps"]);
    assert_eq!(s["simulated_time_s"], t["simulated_time_s"]);
    assert!(!t["resumed_from_s"].as_array().unwrap().is_empty());
}

#[test]
fn sph_resumes_from_a_checkpoint_to_the_same_bytes() {
    checkpoint_kill_resume("sph");
}

#[test]
fn mps_resumes_from_a_checkpoint_to_the_same_bytes() {
    checkpoint_kill_resume("mps");
}

#[test]
fn a_checkpoint_of_another_method_or_a_corrupt_one_is_refused() {
    let dir = temp_dir("foreign");
    let scene = write_scene(&dir, &base_scene());
    let out = dir.join("run");
    let done = wait_with_timeout(
        start(
            &scene,
            &out,
            &["--checkpoint-interval", "0.05", "--t-end", "0.06"],
        ),
        TIMEOUT,
    );
    assert!(done.status.success());
    let path = out.join("checkpoint.state");
    let bytes = std::fs::read(&path).unwrap();
    std::fs::write(&path, &bytes[..bytes.len() / 2]).unwrap();
    let output = resume_output(&out, &[]);
    let message = String::from_utf8_lossy(&output.stderr);
    assert_eq!(output.status.code(), Some(1), "{message}");
    assert!(message.contains("damaged"), "{message}");
    // Restore the checkpoint: a t_end before it is refused, naming the field.
    std::fs::write(&path, &bytes).unwrap();
    let output = resume_output(&out, &["--t-end", "0.01"]);
    let message = String::from_utf8_lossy(&output.stderr);
    assert_eq!(output.status.code(), Some(1), "{message}");
    assert!(message.contains("`t_end`"), "{message}");
    let missing = Command::new(BINARY)
        .args(["resume", dir.join("nowhere").to_str().unwrap()])
        .output()
        .unwrap();
    assert_eq!(missing.status.code(), Some(1));
    assert!(String::from_utf8_lossy(&missing.stderr).contains("checkpoint.state"));
}

fn resume_output(dir: &Path, extra: &[&str]) -> Output {
    Command::new(BINARY)
        .args(["resume", dir.to_str().unwrap(), "--quiet"])
        .args(extra)
        .current_dir(env!("CARGO_MANIFEST_DIR"))
        .output()
        .unwrap()
}

/// Every flipped bit of a checkpoint is refused (200 positions spread over the file, the
/// particle data, the scene text, the run state and the checksum itself), never resumed into a
/// broken row or a longer run; another run's checkpoint copied into the folder is refused,
/// saying what differs; the untouched checkpoint still resumes.
#[test]
fn a_damaged_or_foreign_checkpoint_is_refused_by_name() {
    let dir = temp_dir("flipped");
    let scene = write_scene(&dir, &base_scene());
    let out = dir.join("run");
    let args = ["--checkpoint-interval", "0.02", "--t-end", "0.03"];
    let done = wait_with_timeout(start(&scene, &out, &args), TIMEOUT);
    assert!(done.status.success());
    let path = out.join("checkpoint.state");
    let bytes = std::fs::read(&path).unwrap();
    let csv = std::fs::read(out.join("probes.csv")).unwrap();
    let bits = bytes.len() * 8;
    for k in 0..200 {
        // A spread that hits the start, the end and everything between.
        let bit = if k == 199 {
            bits - 1
        } else {
            k * (bits / 199) + k % 8
        };
        let mut flipped = bytes.clone();
        flipped[bit / 8] ^= 1 << (bit % 8);
        std::fs::write(&path, &flipped).unwrap();
        let output = resume_output(&out, &[]);
        let message = String::from_utf8_lossy(&output.stderr);
        assert_eq!(output.status.code(), Some(1), "bit {bit}: {message}");
        assert!(
            message.contains("checkpoint") && !message.contains("panicked"),
            "bit {bit}: {message}"
        );
        // Nothing was appended to the rows.
        assert_eq!(
            std::fs::read(out.join("probes.csv")).unwrap(),
            csv,
            "bit {bit}"
        );
    }
    // Another run's checkpoint (MPS, and the same method at another dp) copied in.
    for (name, extra) in [("mps", ["--method", "mps"]), ("dp", ["--dp", "0.12"])] {
        let other = dir.join(name);
        let mut other_args = args.to_vec();
        other_args.extend(extra);
        let done = wait_with_timeout(start(&scene, &other, &other_args), TIMEOUT);
        assert!(done.status.success());
        std::fs::copy(other.join("checkpoint.state"), &path).unwrap();
        let output = resume_output(&out, &["--t-end", "0.05"]);
        let message = String::from_utf8_lossy(&output.stderr);
        assert_eq!(output.status.code(), Some(1), "{name}: {message}");
        assert!(message.contains("another run"), "{name}: {message}");
        assert_eq!(
            std::fs::read(out.join("probes.csv")).unwrap(),
            csv,
            "{name}"
        );
    }
    std::fs::write(&path, &bytes).unwrap();
    let output = resume_output(&out, &["--t-end", "0.05"]);
    assert!(
        output.status.success(),
        "{}",
        String::from_utf8_lossy(&output.stderr)
    );
}

/// A stop under GNU `timeout` (SIGTERM to the process, then to its group at once) always
/// lands: an interrupted summary, a checkpoint that resumes, no lock left.
#[test]
fn stops_under_timeout_always_land() {
    if Command::new("timeout").arg("--version").output().is_err() {
        eprintln!("SKIPPED: no `timeout` command");
        return;
    }
    let dir = temp_dir("timeout");
    let scene = write_scene(&dir, &edited("t_end = 0.1", "t_end = 30.0"));
    for k in 0..5 {
        let out = dir.join(format!("stop{k}"));
        let output = Command::new("timeout")
            .arg(format!("{}", 1.0 + 0.3 * k as f64))
            .args([BINARY, "run", scene.to_str().unwrap(), "--quiet", "--out"])
            .arg(&out)
            .args(["--checkpoint-interval", "0.01"])
            .current_dir(env!("CARGO_MANIFEST_DIR"))
            .output()
            .unwrap();
        let message = String::from_utf8_lossy(&output.stderr);
        assert_eq!(output.status.code(), Some(124), "stop {k}: {message}");
        let s = summary(&out);
        assert_eq!(s["status"], "interrupted", "stop {k}: {message}");
        assert!(s["last_checkpoint_s"].as_f64().is_some(), "stop {k}");
        assert!(!out.join(".lock").exists(), "stop {k}: lock left");
        check_csv(&out.join("probes.csv"));
        let reached = s["simulated_time_s"].as_f64().unwrap();
        let resumed = resume_output(&out, &["--t-end", &format!("{}", reached + 0.002)]);
        assert!(
            resumed.status.success(),
            "stop {k}: {}",
            String::from_utf8_lossy(&resumed.stderr)
        );
    }
}

/// Resume gives the uninterrupted run's bytes from checkpoints off the sample grid (every
/// 0.0237 s against rows every 0.001 s) and from the checkpoint of a SIGINT stop, both methods.
#[test]
fn resume_is_byte_identical_from_off_grid_and_signal_checkpoints() {
    for method in ["sph", "mps"] {
        let dir = temp_dir(&format!("offgrid_{method}"));
        let scene = write_scene(&dir, &base_scene());
        let args = ["--method", method, "--checkpoint-interval", "0.0237"];
        let whole = dir.join("whole");
        assert!(wait_with_timeout(start(&scene, &whole, &args), TIMEOUT)
            .status
            .success());
        let expected = std::fs::read(whole.join("probes.csv")).unwrap();
        let killed = dir.join("killed");
        common::kill_at_checkpoint_and_resume(
            BINARY,
            start(&scene, &killed, &args),
            &killed,
            TIMEOUT,
        );
        assert!(
            std::fs::read(killed.join("probes.csv")).unwrap() == expected,
            "{method}: resumed from an off-grid checkpoint, the rows differ"
        );
        // Stops at three moments (one of them, before the fix, fell within a step and a half of
        // a row's time: the resumed run sampled its first row through the search of the
        // solver's construction).
        for delay_ms in [300, 700, 1100] {
            let stopped = dir.join(format!("stopped{delay_ms}"));
            let child = start(&scene, &stopped, &args);
            wait_for("rows", || csv_rows(&stopped.join("probes.csv")) >= 1);
            std::thread::sleep(Duration::from_millis(delay_ms));
            signal_child(&child, "INT");
            let output = wait_with_timeout(child, TIMEOUT);
            if output.status.code() == Some(130) {
                let resumed = resume_output(&stopped, &[]);
                assert!(resumed.status.success());
            }
            assert!(
                std::fs::read(stopped.join("probes.csv")).unwrap() == expected,
                "{method}: resumed from a SIGINT checkpoint ({delay_ms} ms), the rows differ"
            );
        }
    }
}

/// Checkpoint intervals far below the time step do not take the run over (one checkpoint a
/// step and a second of wall time at most); an interval past t_end reports no checkpoint.
#[test]
fn absurd_checkpoint_intervals_neither_livelock_nor_claim_a_checkpoint() {
    let dir = temp_dir("intervals");
    let scene = write_scene(&dir, &base_scene());
    for interval in ["1e-22", "1e-300"] {
        let out = dir.join(format!("tiny{interval}"));
        let started = Instant::now();
        let output = wait_with_timeout(
            start(
                &scene,
                &out,
                &["--checkpoint-interval", interval, "--t-end", "0.02"],
            ),
            TIMEOUT,
        );
        assert!(output.status.success(), "{interval}");
        assert!(
            started.elapsed() < Duration::from_secs(30),
            "{interval}: {:?}",
            started.elapsed()
        );
        assert!(out.join("checkpoint.state").exists());
    }
    let out = dir.join("past");
    let output = wait_with_timeout(
        start(
            &scene,
            &out,
            &["--checkpoint-interval", "1", "--t-end", "0.05"],
        ),
        TIMEOUT,
    );
    assert!(output.status.success());
    assert!(!out.join("checkpoint.state").exists());
    let files = summary(&out)["files"].clone();
    assert!(
        !files
            .as_array()
            .unwrap()
            .iter()
            .any(|f| f == "checkpoint.state"),
        "{files}"
    );
}

/// The command's flags apply before the file is checked (a file's dp 0.6 overridden by
/// `--dp 0.1` runs; its t_end 0 by `--t-end`); a folder name that is not UTF-8 is refused
/// without a panic; coef_sound = 1 with Fourtakas' diffusion (inside the documented range) is
/// refused naming coef_sound instead of ending in NaN.
#[test]
fn flags_apply_before_the_file_is_checked_and_odd_values_are_named() {
    let dir = temp_dir("flags");
    let coarse = write_scene(&dir, &edited("dp = 0.1", "dp = 0.6"));
    let out = dir.join("dp");
    let output = wait_with_timeout(
        start(&coarse, &out, &["--dp", "0.1", "--t-end", "0.005"]),
        TIMEOUT,
    );
    assert!(
        output.status.success(),
        "{}",
        String::from_utf8_lossy(&output.stderr)
    );
    let zero = write_scene(&dir, &edited("t_end = 0.1", "t_end = 0.0"));
    let output = wait_with_timeout(start(&zero, &out, &["--t-end", "0.005"]), TIMEOUT);
    assert!(
        output.status.success(),
        "{}",
        String::from_utf8_lossy(&output.stderr)
    );
    let scene = write_scene(&dir, &base_scene());
    use std::os::unix::ffi::OsStrExt;
    let odd = std::ffi::OsStr::from_bytes(b"/tmp/meshfree-\xff-out");
    let output = Command::new(BINARY)
        .args(["run", scene.to_str().unwrap(), "--quiet", "--out"])
        .arg(odd)
        .output()
        .unwrap();
    let message = String::from_utf8_lossy(&output.stderr);
    assert_eq!(output.status.code(), Some(1), "{message}");
    assert!(
        message.contains("UTF-8") && !message.contains("panicked"),
        "{message}"
    );
    let slow = write_scene(&dir, &edited("[sph]\n", "[sph]\ncoef_sound = 1.0\n"));
    let output = wait_with_timeout(
        start(&slow, &dir.join("slow"), &["--t-end", "0.01"]),
        TIMEOUT,
    );
    let message = String::from_utf8_lossy(&output.stderr);
    assert_eq!(output.status.code(), Some(1), "{message}");
    assert!(message.contains("coef_sound"), "{message}");
}
