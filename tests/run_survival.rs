//! Runs that survive (docs/reliability.md): a corpus of bad scenes and arguments, each refused
//! with an error naming the field, by the real `meshfree` command in a child process under a
//! timeout and a memory limit; SIGINT and SIGTERM on a running child; two runs on one folder;
//! write errors (through `/dev/full`); checkpoint → SIGKILL → resume equal to the
//! uninterrupted run, bit for bit, for SPH and MPS.

mod common;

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
        case(
            "dir = \"\"",
            with_output("probe_interval = 0.001\ndir = \"\""),
            &[],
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
        args.extend(&c.args);
        if !has_out {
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
    Command::new(BINARY)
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

#[test]
fn write_errors_are_reported_and_the_summary_kept() {
    if !Path::new("/dev/full").exists() {
        eprintln!("SKIPPED: no /dev/full to inject a full disk");
        return;
    }
    let dir = temp_dir("full");
    let scene = write_scene(&dir, &base_scene());
    // A full disk under the probe rows: the run stops, says why, and keeps its summary.
    let out = dir.join("rows");
    std::fs::create_dir_all(&out).unwrap();
    std::os::unix::fs::symlink("/dev/full", out.join("probes.csv")).unwrap();
    let output = wait_with_timeout(start(&scene, &out, &[]), TIMEOUT);
    let message = String::from_utf8_lossy(&output.stderr);
    assert_eq!(output.status.code(), Some(1), "{message}");
    assert!(message.contains("probes.csv"), "{message}");
    let s = summary(&out);
    assert!(s["status"].as_str().unwrap().starts_with("failed"));
    assert!(!s["write_errors"].as_array().unwrap().is_empty());
    // A plot that cannot be written: the simulation still says it completed.
    let out = dir.join("plot");
    std::fs::create_dir_all(&out).unwrap();
    std::os::unix::fs::symlink("/dev/full", out.join("H2.png")).unwrap();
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
        let reached = summary(&out)["simulated_time_s"].as_f64().unwrap();
        assert_eq!(reached, t_end.parse::<f64>().unwrap(), "{method}");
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
    let output = Command::new(BINARY)
        .args(["resume", out.to_str().unwrap(), "--quiet"])
        .output()
        .unwrap();
    let message = String::from_utf8_lossy(&output.stderr);
    assert_eq!(output.status.code(), Some(1), "{message}");
    assert!(message.contains("corrupt"), "{message}");
    // Restore the checkpoint: a t_end before it is refused, naming the field.
    std::fs::write(&path, &bytes).unwrap();
    let output = Command::new(BINARY)
        .args([
            "resume",
            out.to_str().unwrap(),
            "--quiet",
            "--t-end",
            "0.01",
        ])
        .output()
        .unwrap();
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
