//! Renders the Kleefsman dam break at a few instants as one PNG: the particles seen from the
//! side (x–z), the water coloured by its speed, the tank's floor and the box in grey. The
//! picture at the top of the README is this example's output.
//!
//! ```text
//! cargo run --release --features scene --example render_snapshot -- \
//!     [--method mps|sph] [--dp 0.05] [--times 0.4,0.6,1.2] [--out docs/img/kleefsman_mps.png]
//! ```

use meshfree::core::ParticleSet;
use meshfree::scene::{cases, plot, Engine, Method};
use plotters::prelude::*;
use std::error::Error;
use std::path::PathBuf;

/// Speed (m/s) at the hot end of the colour scale: about the front's `√(2 g H)` for H = 0.55 m.
const TOP_SPEED: f64 = 3.3;

fn colour(speed: f64) -> RGBColor {
    // Blue (still) to white (fast), the water's colours.
    let s = (speed / TOP_SPEED).clamp(0.0, 1.0);
    let mix = |a: f64, b: f64| (a + (b - a) * s) as u8;
    RGBColor(mix(20.0, 235.0), mix(70.0, 245.0), mix(180.0, 255.0))
}

fn main() -> Result<(), Box<dyn Error>> {
    let (mut method, mut dp) = (Method::Mps, 0.05);
    let mut times = vec![0.4, 0.6, 1.2];
    let mut out = PathBuf::from("docs/img/kleefsman_mps.png");
    let mut args = std::env::args().skip(1);
    while let Some(flag) = args.next() {
        let mut value = || args.next().ok_or(format!("{flag} needs a value"));
        match flag.as_str() {
            "--method" => method = value()?.parse()?,
            "--dp" => dp = value()?.parse()?,
            "--times" => {
                times = value()?
                    .split(',')
                    .map(str::parse)
                    .collect::<Result<_, _>>()?
            }
            "--out" => out = PathBuf::from(value()?),
            other => return Err(format!("unknown argument `{other}`").into()),
        }
    }
    let t_end = times.iter().copied().fold(0.0, f64::max);
    let scene = cases::kleefsman(method, dp, t_end)?;
    let (mut engine, _) = Engine::build(&scene)?;
    let mut frames = Vec::new();
    for &t in &times {
        engine.advance_to(t)?;
        let mut state = ParticleSet::new();
        engine.solver().read_state(&mut state)?;
        frames.push((t, state));
        println!("t = {t} s: {} steps", engine.solver().steps());
    }

    plot::register_font();
    if let Some(dir) = out.parent() {
        std::fs::create_dir_all(dir)?;
    }
    let (width, height) = (1100u32, 300 * frames.len() as u32);
    let root = BitMapBackend::new(&out, (width, height)).into_drawing_area();
    root.fill(&WHITE)?;
    let (x_range, z_range) = (-0.05..3.27, -0.05..1.05);
    for (area, (t, state)) in root.split_evenly((frames.len(), 1)).iter().zip(&frames) {
        let mut chart = ChartBuilder::on(area)
            .caption(
                format!("{} at dp {dp} m, t = {t} s", method.name().to_uppercase()),
                ("sans-serif", 18),
            )
            .margin(8)
            .x_label_area_size(24)
            .y_label_area_size(36)
            .build_cartesian_2d(x_range.clone(), z_range.clone())?;
        chart
            .configure_mesh()
            .disable_mesh()
            .x_desc("x (m)")
            .y_desc("z (m)")
            .draw()?;
        // Solids first, then the water over them; the deepest y drawn first, so the water at
        // the front of the tank covers what is behind it.
        let mut order: Vec<usize> = (0..state.len()).collect();
        order.sort_by(|&a, &b| {
            let (ya, yb) = (state.positions()[a].y, state.positions()[b].y);
            yb.partial_cmp(&ya).unwrap_or(std::cmp::Ordering::Equal)
        });
        let (solids, water): (Vec<usize>, Vec<usize>) = order
            .into_iter()
            .partition(|&i| !state.kinds()[i].is_fluid());
        // Only the box and the floor: the tank's side walls would hide everything.
        let shown = |i: &&usize| {
            let x = state.positions()[**i];
            x.y > 0.0 && x.y < 1.0 && x.x > 0.0 && x.x < 3.22
        };
        chart.draw_series(solids.iter().filter(shown).map(|&i| {
            let x = state.positions()[i];
            Circle::new((x.x, x.z), 2, RGBColor(150, 150, 150).filled())
        }))?;
        chart.draw_series(water.iter().map(|&i| {
            let (x, v) = (state.positions()[i], state.velocities()[i]);
            Circle::new((x.x, x.z), 2, colour(v.norm()).filled())
        }))?;
    }
    root.present()?;
    println!("wrote {}", out.display());
    Ok(())
}
