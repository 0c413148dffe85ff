//! Scores Kleefsman runs (outputs of `dambreak_kleefsman`) against
//! `data/kleefsman_experiment.csv`: pressure impulses at P1 and P3 over 0–6 s (as in
//! Table 2 of the reference paper), RMSE of H2 and H4 over 0–6 s, the arrival time of the
//! front at H2 and of the first P1 peak, with each run's cost. Prints a Markdown table and
//! writes the speed-versus-accuracy plots.
//!
//! With `--aureli`, the run folders are Case 2 runs (`dambreak_aureli`): it prints the
//! arrival and the peak of the force `Fx` and plots the series (no measured series of
//! Case 2 is in `data/`).
//!
//! ```text
//! cargo run --release --features scene --example validation_report -- --plots docs/img RUN_DIR...
//! cargo run --release --features scene --example validation_report -- --aureli --plots docs/img RUN_DIR...
//! ```

use meshfree::scene::plot::{line_plot, read_csv_columns, Series};
use std::collections::BTreeMap;
use std::path::{Path, PathBuf};
use std::process::ExitCode;

const EXPERIMENT: &str = "data/kleefsman_experiment.csv";
const T_END: f64 = 6.0;

fn impulse(series: &[(f64, f64)]) -> f64 {
    series
        .windows(2)
        .filter(|w| w[1].0 <= T_END + 1e-9)
        .map(|w| 0.5 * (w[0].1 + w[1].1) * (w[1].0 - w[0].0))
        .sum()
}

/// Linear interpolation of a time series (sorted by time).
fn at(series: &[(f64, f64)], t: f64) -> Option<f64> {
    let k = series.partition_point(|p| p.0 < t);
    if k == 0 || k >= series.len() {
        return None;
    }
    let (a, b) = (series[k - 1], series[k]);
    Some(a.1 + (b.1 - a.1) * (t - a.0) / (b.0 - a.0))
}

fn rmse(simulated: &[(f64, f64)], measured: &[(f64, f64)]) -> f64 {
    let errors: Vec<f64> = measured
        .iter()
        .filter(|p| p.0 <= T_END)
        .filter_map(|&(t, v)| at(simulated, t).map(|s| (s - v).powi(2)))
        .collect();
    (errors.iter().sum::<f64>() / errors.len().max(1) as f64).sqrt()
}

/// First time the series reaches `level`.
fn arrival(series: &[(f64, f64)], level: f64) -> f64 {
    series
        .iter()
        .find(|p| p.1 >= level)
        .map_or(f64::NAN, |p| p.0)
}

/// Time of the largest value within the first second (the first impact on the box).
fn first_peak(series: &[(f64, f64)]) -> f64 {
    series
        .iter()
        .filter(|p| p.0 <= 1.0)
        .fold((f64::NAN, f64::NEG_INFINITY), |best, p| {
            if p.1 > best.1 {
                (p.0, p.1)
            } else {
                best
            }
        })
        .0
}

struct Run {
    label: String,
    dp: f64,
    wall: f64,
    impulse_error: f64,
    rmse_h: f64,
}

fn main() -> ExitCode {
    let mut args: Vec<String> = std::env::args().skip(1).collect();
    let mut plots = None;
    if let Some(k) = args.iter().position(|a| a == "--plots") {
        if k + 1 >= args.len() {
            eprintln!("error: missing folder after --plots");
            return ExitCode::FAILURE;
        }
        plots = Some(PathBuf::from(args.remove(k + 1)));
        args.remove(k);
    }
    let aureli = args
        .iter()
        .position(|a| a == "--aureli")
        .map(|k| args.remove(k))
        .is_some();
    let result = if aureli {
        force_report(&args, plots.as_deref())
    } else {
        report(&args, plots.as_deref())
    };
    match result {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("error: {e}");
            ExitCode::FAILURE
        }
    }
}

fn report(dirs: &[String], plots: Option<&Path>) -> Result<(), Box<dyn std::error::Error>> {
    let experiment = Path::new(EXPERIMENT);
    let measured = |c: &str| read_csv_columns(experiment, "time_s", c);
    let (e_h2, e_h4, e_p1, e_p3) = (
        measured("H2_m")?,
        measured("H4_m")?,
        measured("P1_Pa")?,
        measured("P3_Pa")?,
    );
    let (i1, i3) = (impulse(&e_p1), impulse(&e_p3));
    println!("Experiment: I(P1) = {i1:.0} Pa·s, I(P3) = {i3:.0} Pa·s, H2 arrival {:.3} s, first P1 peak {:.3} s\n", arrival(&e_h2, 0.02), first_peak(&e_p1));
    println!("| run | dp (m) | I(P1) Pa·s | dev. | I(P3) Pa·s | dev. | RMSE H2 (m) | RMSE H4 (m) | H2 arrival (s) | P1 peak (s) | particles | steps | wall (s) | particle-steps/s | threads |");
    println!("|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|");
    let mut runs = Vec::new();
    for dir in dirs {
        let dir = Path::new(dir);
        let probes = dir.join("probes.csv");
        let col = |c: &str| read_csv_columns(&probes, "time_s", c);
        let (h2, h4, p1, p3) = (col("H2_m")?, col("H4_m")?, col("P1_Pa")?, col("P3_Pa")?);
        let summary: serde_json::Value =
            serde_json::from_str(&std::fs::read_to_string(dir.join("summary.json"))?)?;
        let method = summary["method"].as_str().unwrap_or("?").to_uppercase();
        // The boundary model from the solver's own description (runs before issue 12 name
        // none of their scene: they are DBC).
        let boundary_name = match summary["parameters"].as_str() {
            Some(p) if p.contains("(mDBC)") => "mDBC",
            _ => "DBC",
        };
        let label = match summary["scene_definition"]["sph"]["alpha"].as_f64() {
            Some(alpha) if method == "SPH" => format!("SPH {boundary_name} α = {alpha}"),
            _ if method == "SPH" => format!("SPH {boundary_name} α = 0.01"),
            _ => method.clone(),
        };
        let (s1, s3) = (impulse(&p1), impulse(&p3));
        let (d1, d3) = (100.0 * (s1 - i1) / i1, 100.0 * (s3 - i3) / i3);
        let (r2, r4) = (rmse(&h2, &e_h2), rmse(&h4, &e_h4));
        let dp = summary["dp"].as_f64().unwrap_or(f64::NAN);
        let wall = summary["wall_time_s"].as_f64().unwrap_or(f64::NAN);
        println!(
            "| {label} | {dp} | {s1:.0} | {d1:+.1} % | {s3:.0} | {d3:+.1} % | {r2:.4} | {r4:.4} | {:.3} | {:.3} | {} | {} | {wall:.0} | {:.2e} | {} |",
            arrival(&h2, 0.02),
            first_peak(&p1),
            summary["particles"],
            summary["steps"],
            summary["particle_steps_per_s"].as_f64().unwrap_or(f64::NAN),
            summary["threads"],
        );
        runs.push(Run {
            label,
            dp,
            wall,
            impulse_error: 0.5 * (d1.abs() + d3.abs()),
            rmse_h: 0.5 * (r2 + r4),
        });
    }
    if let Some(dir) = plots {
        std::fs::create_dir_all(dir)?;
        let mut groups: BTreeMap<String, Vec<&Run>> = BTreeMap::new();
        for r in &runs {
            groups.entry(r.label.clone()).or_default().push(r);
        }
        for (file, title, y_label, value) in [
            (
                "kleefsman_impulse_error_vs_wall_time.png",
                "Kleefsman: mean |impulse deviation| at P1, P3 vs wall time",
                "mean |deviation| (%)",
                (|r: &Run| r.impulse_error) as fn(&Run) -> f64,
            ),
            (
                "kleefsman_gauge_rmse_vs_wall_time.png",
                "Kleefsman: mean RMSE of H2, H4 vs wall time",
                "RMSE (m)",
                |r: &Run| r.rmse_h,
            ),
        ] {
            let points: Vec<(String, Vec<(f64, f64)>)> = groups
                .iter()
                .map(|(label, rs)| {
                    let mut pts: Vec<(f64, f64)> = rs.iter().map(|r| (r.wall, value(r))).collect();
                    pts.sort_by(|a, b| a.0.total_cmp(&b.0));
                    (
                        format!(
                            "{label} (dp {})",
                            rs.iter()
                                .map(|r| r.dp.to_string())
                                .collect::<Vec<_>>()
                                .join(", ")
                        ),
                        pts,
                    )
                })
                .collect();
            let series: Vec<Series> = points
                .iter()
                .map(|(l, p)| Series {
                    label: l,
                    points: p,
                })
                .collect();
            line_plot(
                &dir.join(file),
                title,
                "wall time (s, 1 thread)",
                y_label,
                &series,
                false,
            )?;
        }
    }
    Ok(())
}

/// Case 2: arrival (first |Fx| > 0.1 N) and peak of the force on the block, and a plot.
fn force_report(dirs: &[String], plots: Option<&Path>) -> Result<(), Box<dyn std::error::Error>> {
    println!("| run | dp (m) | force arrival (s) | peak Fx (N) | at (s) | particles | steps | wall (s) | particle-steps/s | threads |");
    println!("|---|---|---|---|---|---|---|---|---|---|");
    let mut all = Vec::new();
    for dir in dirs {
        let dir = Path::new(dir);
        let fx = read_csv_columns(&dir.join("probes.csv"), "time_s", "Fx_N")?;
        let summary: serde_json::Value =
            serde_json::from_str(&std::fs::read_to_string(dir.join("summary.json"))?)?;
        let label = format!(
            "{} dp {}",
            summary["method"].as_str().unwrap_or("?").to_uppercase(),
            summary["dp"]
        );
        let arrival = fx
            .iter()
            .find(|p| p.1.abs() > 0.1)
            .map_or(f64::NAN, |p| p.0);
        let peak = fx.iter().fold((f64::NAN, f64::NEG_INFINITY), |b, p| {
            if p.1 > b.1 {
                *p
            } else {
                b
            }
        });
        println!(
            "| {label} | {} | {arrival:.3} | {:.2} | {:.3} | {} | {} | {:.0} | {:.2e} | {} |",
            summary["dp"],
            peak.1,
            peak.0,
            summary["particles"],
            summary["steps"],
            summary["wall_time_s"].as_f64().unwrap_or(f64::NAN),
            summary["particle_steps_per_s"].as_f64().unwrap_or(f64::NAN),
            summary["threads"]
        );
        all.push((label, fx));
    }
    if let Some(dir) = plots {
        std::fs::create_dir_all(dir)?;
        let series: Vec<Series> = all
            .iter()
            .map(|(l, p)| Series {
                label: l,
                points: p,
            })
            .collect();
        line_plot(
            &dir.join("aureli_force.png"),
            "Aureli (reconstructed flume): force on the block's upstream face",
            "time (s)",
            "Fx (N)",
            &series,
            false,
        )?;
    }
    Ok(())
}
