//! The two validation cases of the reference paper as scenes: the MARIN dam break with a box
//! (Kleefsman et al. 2005, J. Comput. Phys. 206, 363–393) and the dam-break wave on a block of
//! Aureli et al. (2015, Adv. Water Resour. 76, 29–42).

use crate::error::SceneError;
use crate::spec::{Comparison, Face, LinearMotionSpec, Method, ProbeSpec, Scene, Shape};

/// The absolute path of `name` in the repository's `data/` folder (the measured series the
/// cases compare against, shipped with the project), as a string for [`Comparison::file`].
pub fn data_file(name: &str) -> String {
    let path = std::path::Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("../../data")
        .join(name);
    std::fs::canonicalize(&path)
        .unwrap_or(path)
        .display()
        .to_string()
}

/// Case 1: the MARIN dam break with a box (Kleefsman et al. 2005, SPHERIC Test 2), with the
/// gauges H1–H4 and the pressure sensors P1–P8 of `cases.md`, compared with the measured H2,
/// H4, P1 and P3 of the repository's `data/kleefsman_experiment.csv` ([`data_file`]; a plot
/// whose data file is missing is skipped with a warning). SPH runs with mDBC walls, the
/// low-dissipation Riemann term between fluid particles (`sph.riemann`), Fourtakas'
/// diffusion between fluid particles (`sph.diffusion = "fourtakas"`) and the free surface
/// without tension (`sph.free_surface_pressure = "non_negative"`);
/// [`SphSettings::use_paper_pair_law`](crate::SphSettings::use_paper_pair_law) gives
/// the paper's formulation back. MPS runs the mixed source of Tanaka & Masunaga (2010,
/// `mps.source = "mixed"`); `mps.source = None` gives the paper's Eq. (13) back.
pub fn kleefsman(method: Method, dp: f64, t_end: f64) -> Result<Scene, SceneError> {
    let gauge = |name: &str, x: f64| ProbeSpec::Gauge {
        name: name.into(),
        x,
        y: 0.5,
        z_min: None,
        z_max: None,
    };
    // Each sensor twice: on the face at its exact coordinates (`P1`…, reading "surface") and
    // by Eq. (16) of the paper h into the fluid (`P1e`…); docs/validation.md reports both.
    let sensor =
        |name: &str, position: [f64; 3], normal: [f64; 3], reading: &str| ProbeSpec::Pressure {
            name: name.into(),
            position,
            normal,
            offset: None,
            reading: Some(reading.into()),
        };
    let front = [1.0, 0.0, 0.0];
    let up = [0.0, 0.0, 1.0];
    let data = data_file("kleefsman_experiment.csv");
    let compare = |probe: &str, column: &str| Comparison {
        probe: probe.into(),
        file: data.clone(),
        column: column.into(),
    };
    Scene::builder("kleefsman", method, dp, t_end)
        .tank([0.0; 3], [3.22, 1.0, 1.0])
        .fluid_block(Shape::cuboid([1.992, 0.0, 0.0], [3.22, 1.0, 0.55]))
        .solid(
            "box",
            Shape::cuboid([0.6635, 0.2955, 0.0], [0.8245, 0.6985, 0.161]),
        )
        .probe(gauge("H1", 0.496))
        .probe(gauge("H2", 0.992))
        .probe(gauge("H3", 1.488))
        .probe(gauge("H4", 2.638))
        .with(|s| {
            let sensors = [
                ("P1", [0.8245, 0.471, 0.021], front),
                ("P2", [0.8245, 0.471, 0.061], front),
                ("P3", [0.8245, 0.471, 0.101], front),
                ("P4", [0.8245, 0.471, 0.141], front),
                ("P5", [0.8035, 0.471, 0.161], up),
                ("P6", [0.7635, 0.471, 0.161], up),
                ("P7", [0.7235, 0.471, 0.161], up),
                ("P8", [0.6835, 0.471, 0.161], up),
            ];
            for (reading, suffix) in [("surface", ""), ("shepard", "e")] {
                for (name, position, normal) in sensors {
                    s.probes.push(sensor(
                        &format!("{name}{suffix}"),
                        position,
                        normal,
                        reading,
                    ));
                }
            }
            s.output.compare = vec![
                compare("H2", "H2_m"),
                compare("H4", "H4_m"),
                compare("P1", "P1_Pa"),
                compare("P3", "P3_Pa"),
            ];
            // Chosen by measurement on this case at dp 0.05, 0.04 and 0.03 against the
            // paper's formulation (docs/validation-history.md, "The dp 0.03 run, and the choice"):
            // the impact rings less and the P1 impulse converges on both readings.
            s.sph.riemann = Some(true);
            // Chosen by measurement on this case at dp 0.05 and 0.04 against the tension case
            // (docs/validation.md, "SPH's suction on the top of the box"): no suction on the
            // top of the box over the impact, and with the diffusion off the walls no water
            // through the floor; both complete 6 s, where the tension case stopped at dp 0.04.
            s.sph.diffusion = Some("fourtakas".into());
            s.sph.free_surface_pressure = Some("non_negative".into());
            // Chosen by measurement at dp 0.05 against Eq. (13) (docs/validation.md, "MPS's
            // impact: the mixed source"): the velocity-divergence term restores the impact
            // that Eq. (13)'s relaxation of 0.01 smears (first P1 peak by Eq. 16 9.4 kPa at
            // 0.424 s against 2.5 kPa at 0.493 s; 11.2 kPa at 0.415 s measured), and a still
            // tank keeps its level (0.554 m of 0.55 after 2 s; 0.533 m with Eq. (13)).
            s.mps.source = Some("mixed".into());
        })
        .build()
}

/// Case 2 (Aureli et al. 2015): a dam-break wave on a dry bed hitting a block, the gate lifted
/// at 1.25 m/s. Only the reservoir depth (0.1 m), the gate speed and the reservoir plan area
/// (≈ 0.95 m², from the paper's particle counts) are known; every other dimension here is a
/// **reconstruction**, a parameter of the scene with its default stated.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct AureliFlume {
    /// Flume width, m (reconstruction: 1.0).
    pub width: f64,
    /// Reservoir length upstream of the gate, m (reconstruction: 0.95, so the plan area is the
    /// known ≈ 0.95 m²).
    pub reservoir_length: f64,
    /// Reservoir water depth, m (known: 0.1).
    pub water_depth: f64,
    /// Channel length downstream of the gate, m (reconstruction: 1.5).
    pub channel_length: f64,
    /// Gate thickness, m (reconstruction: 0.015; at least 3 dp is used).
    pub gate_thickness: f64,
    /// Gate lifting speed, m/s (known: 1.25).
    pub gate_speed: f64,
    /// Distance from the gate's downstream face to the block's upstream face, m
    /// (reconstruction: 0.6).
    pub block_distance: f64,
    /// Block length along the flow, width across and height, m (reconstruction:
    /// 0.12 × 0.3 × 0.2), centred across the flume.
    pub block_size: [f64; 3],
    /// Height of the flume walls, m (reconstruction: 0.3).
    pub wall_height: f64,
}

impl Default for AureliFlume {
    fn default() -> Self {
        Self {
            width: 1.0,
            reservoir_length: 0.95,
            water_depth: 0.1,
            channel_length: 1.5,
            gate_thickness: 0.015,
            gate_speed: 1.25,
            block_distance: 0.6,
            block_size: [0.12, 0.3, 0.2],
            wall_height: 0.3,
        }
    }
}

impl AureliFlume {
    /// The scene: reservoir at `x ∈ [0, reservoir_length]`, the gate beyond it lifted from
    /// t = 0 until it clears the walls, the block downstream with a force probe `Fx` on its
    /// upstream face.
    pub fn scene(&self, method: Method, dp: f64, t_end: f64) -> Result<Scene, SceneError> {
        // A gate thinner than three spacings would hold no particle layer to speak of.
        let gate_thickness = self.gate_thickness.max(3.0 * dp);
        let length = self.reservoir_length + gate_thickness + self.channel_length;
        let gate_x = self.reservoir_length;
        let block_x = gate_x + gate_thickness + self.block_distance;
        let [bl, bw, bh] = self.block_size;
        let y0 = 0.5 * (self.width - bw);
        // The gate stops once it is a wall height above the bed: clear of the flow, inside
        // the domain.
        let lift_time = self.wall_height / self.gate_speed;
        Scene::builder("aureli", method, dp, t_end)
            .tank([0.0; 3], [length, self.width, self.wall_height])
            .fluid_block(Shape::cuboid(
                [0.0, 0.0, 0.0],
                [self.reservoir_length, self.width, self.water_depth],
            ))
            .moving_solid(
                "gate",
                Shape::cuboid(
                    [gate_x, 0.0, 0.0],
                    [gate_x + gate_thickness, self.width, self.wall_height],
                ),
                LinearMotionSpec {
                    velocity: [0.0, 0.0, self.gate_speed],
                    start: 0.0,
                    stop: Some(lift_time),
                },
            )
            .solid(
                "block",
                Shape::cuboid([block_x, y0, 0.0], [block_x + bl, y0 + bw, bh]),
            )
            .probe(ProbeSpec::Force {
                name: "Fx".into(),
                solid: "block".into(),
                face: Face::MinX,
                component: Some(0),
            })
            .with(|s| {
                // Room above the walls for the lifted gate.
                let (lo, mut hi) = s.domain_bounds();
                hi[2] = 2.0 * self.wall_height + 4.0 * dp;
                s.domain = Some(crate::spec::Domain { min: lo, max: hi });
            })
            .build()
    }
}
