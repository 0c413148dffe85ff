//! Starting a case on N ranks and comparing what rank 0 gathered with a run in one process.

use meshfree::core::{ParticleSet, Real};
use std::fmt::Write as _;
use std::path::{Path, PathBuf};
use std::process::{Command, Stdio};
use std::time::{Duration, Instant};

/// One MPI job at a time in this test binary: on a machine of few cores (CI has two), two jobs
/// of 2–3 ranks each, waiting on each other's cores, take far longer than twice one.
static ONE_JOB: std::sync::Mutex<()> = std::sync::Mutex::new(());

/// Holds the machine for one MPI job (see [`ONE_JOB`]) until dropped.
pub fn one_job() -> std::sync::MutexGuard<'static, ()> {
    ONE_JOB
        .lock()
        .unwrap_or_else(|poisoned| poisoned.into_inner())
}

/// The case a rank runs, and where rank 0 writes what it gathered.
pub const CASE: &str = "MESHFREE_MPI_CASE";
pub const OUT: &str = "MESHFREE_MPI_OUT";

/// Every particle, sorted by id: `id kind x… v… ρ p m`, full precision.
pub fn describe<T: Real, const D: usize>(p: &ParticleSet<T, D>) -> String {
    let mut order: Vec<usize> = (0..p.len()).collect();
    order.sort_by_key(|&i| p.ids()[i]);
    let mut out = String::new();
    for i in order {
        write!(out, "{} {}", p.ids()[i], p.kinds()[i] as u8).unwrap();
        for c in p.positions()[i].iter().chain(p.velocities()[i].iter()) {
            write!(out, " {:?}", c.to_f64()).unwrap();
        }
        writeln!(
            out,
            " {:?} {:?} {:?}",
            p.densities()[i].to_f64(),
            p.pressures()[i].to_f64(),
            p.masses()[i].to_f64()
        )
        .unwrap();
    }
    out
}

pub struct Parsed {
    pub ids: Vec<u32>,
    pub kinds: Vec<u8>,
    pub values: Vec<Vec<f64>>,
}

pub fn parse(text: &str) -> Parsed {
    let mut parsed = Parsed {
        ids: Vec::new(),
        kinds: Vec::new(),
        values: Vec::new(),
    };
    for line in text.lines() {
        let mut words = line.split_whitespace();
        parsed.ids.push(words.next().unwrap().parse().unwrap());
        parsed.kinds.push(words.next().unwrap().parse().unwrap());
        parsed
            .values
            .push(words.map(|w| w.parse::<f64>().unwrap()).collect());
    }
    parsed
}

/// `mpirun -np ranks` on `rank_entry` with `case`, writing rank 0's file to `out`; its exit
/// status and the ranks' output. Fails the test if the ranks have not all ended within `limit`.
pub fn spawn_ranks(
    ranks: usize,
    case: &str,
    out: &Path,
    limit: Duration,
) -> (std::process::ExitStatus, String) {
    let _job = one_job();
    let exe = std::env::current_exe().unwrap();
    let mut child = Command::new("mpirun")
        .args(["--allow-run-as-root", "--oversubscribe", "-np"])
        .arg(ranks.to_string())
        .arg(&exe)
        .args([
            "--ignored",
            "--exact",
            "rank_entry",
            "--nocapture",
            "--test-threads=1",
        ])
        .env(CASE, case)
        .env(OUT, out)
        .env("RAYON_NUM_THREADS", "1")
        .env("OMPI_MCA_rmaps_base_oversubscribe", "1")
        // A rank that waits gives its core up (OpenMPI spins by default unless it sees the
        // machine oversubscribed, and a third rank on two cores is).
        .env("OMPI_MCA_mpi_yield_when_idle", "1")
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .expect("mpirun (OpenMPI) on the PATH: scripts/test installs it");
    let started = Instant::now();
    loop {
        if child.try_wait().unwrap().is_some() {
            break;
        }
        if started.elapsed() > limit {
            child.kill().unwrap();
            panic!("{ranks} ranks of `{case}` still running after {limit:?}: a hang");
        }
        std::thread::sleep(Duration::from_millis(50));
    }
    let output = child.wait_with_output().unwrap();
    let log = format!(
        "{}{}",
        String::from_utf8_lossy(&output.stdout),
        String::from_utf8_lossy(&output.stderr)
    );
    (output.status, log)
}

pub fn case_dir(ranks: usize, case: &str) -> PathBuf {
    let dir = std::env::temp_dir().join(format!(
        "meshfree-mpi-{}-{}-{ranks}",
        std::process::id(),
        case.replace(':', "-")
    ));
    std::fs::create_dir_all(&dir).unwrap();
    dir
}

/// [`spawn_ranks`] for a case that ends: rank 0's file, its exchange counts, the ranks' output.
pub fn mpirun(ranks: usize, case: &str, limit: Duration) -> (String, String, String) {
    let out = case_dir(ranks, case).join("rank0.txt");
    let _ = std::fs::remove_file(&out);
    let (_, log) = spawn_ranks(ranks, case, &out, limit);
    let text = std::fs::read_to_string(&out).unwrap_or_else(|_| panic!("no output:\n{log}"));
    let stats = std::fs::read_to_string(out.with_extension("stats")).unwrap_or_default();
    (text, stats, log)
}

/// [`spawn_ranks`] for a case whose status is what counts.
pub fn mpirun_status(
    ranks: usize,
    case: &str,
    limit: Duration,
) -> (std::process::ExitStatus, String) {
    let out = case_dir(ranks, case).join("rank0.txt");
    spawn_ranks(ranks, case, &out, limit)
}

/// Largest difference of each value column between two descriptions, after checking that they
/// hold the same particles with the same kinds and masses.
pub fn largest_differences(reference: &str, decomposed: &str) -> Vec<f64> {
    let (a, b) = (parse(reference), parse(decomposed));
    assert_eq!(a.ids, b.ids, "the same particles, each once");
    assert_eq!(a.kinds, b.kinds);
    let columns = a.values[0].len();
    let mut worst = vec![0.0f64; columns];
    for (x, y) in a.values.iter().zip(&b.values) {
        assert_eq!(x[columns - 1], y[columns - 1], "mass travels exactly");
        for k in 0..columns - 1 {
            worst[k] = worst[k].max((x[k] - y[k]).abs());
        }
    }
    worst
}

/// The largest position and velocity differences among [`largest_differences`]' columns
/// (positions first, then velocities, `dims` each).
pub fn motion_differences(worst: &[f64], dims: usize) -> (f64, f64) {
    let largest = |c: &[f64]| c.iter().fold(0.0f64, |a, &b| a.max(b));
    (largest(&worst[..dims]), largest(&worst[dims..2 * dims]))
}

/// The ranks' output lines that report the error containing `marker` ("rank N: …"): one a
/// rank, the same text after `marker` on each, and none relayed twice ("failed: rank").
pub fn assert_every_rank_stopped_with_one_error(log: &str, ranks: usize, marker: &str) {
    let lines: Vec<&str> = log
        .lines()
        .filter(|l| l.contains(marker))
        .filter_map(|l| l.find("rank ").map(|k| &l[k..]))
        .collect();
    assert_eq!(
        lines.len(),
        ranks,
        "every rank stopped with an error:\n{log}"
    );
    let message = |l: &str| l.split_once(marker).map(|(_, m)| m.to_string());
    assert!(
        lines.iter().all(|l| message(l) == message(lines[0])),
        "the same error on every rank:\n{log}"
    );
    assert!(
        lines.iter().all(|l| !l.contains("failed: rank")),
        "no error relayed twice:\n{log}"
    );
}

/// The fluid each rank owned at the start, from the lines `owned at the start: N` a case
/// prints on every rank; asserts that there is one a rank, that one of them is empty (the
/// cases built for it put their water in fewer slabs than ranks) and that they add up to
/// `fluid`.
pub fn assert_a_rank_starts_empty(log: &str, ranks: usize, fluid: usize) -> Vec<usize> {
    let owned: Vec<usize> = log
        .lines()
        .filter_map(|l| l.split("owned at the start: ").nth(1))
        .map(|n| n.trim().parse().unwrap())
        .collect();
    assert_eq!(owned.len(), ranks, "{log}");
    assert!(
        owned.contains(&0),
        "some rank starts without fluid: {owned:?}"
    );
    assert_eq!(owned.iter().sum::<usize>(), fluid);
    owned
}
