//! The scene's probes read across the ranks of a decomposed run, each rank over the particles
//! it owns. Every scene probe's value is put together from sums, a maximum or a nearest
//! particle over particles, so each rank computes its part over its own particles and the
//! parts are combined: a few numbers a probe travel, where gathering moved every particle the
//! probes read to rank 0 at each sample.
//!
//! - a gauge: the filling fraction at each of its sampling points (a sum), then the height;
//! - Eq. (16): the Shepard sums `Σ P W` and `Σ W`;
//! - the surface reading: the corrected interpolation's moments at the node (20 sums), then
//!   the solve and the extrapolation to the wall;
//! - MPS's sensor: each rank's nearest wall particle, then the nearest of those (the lower rank
//!   where two are equally near);
//! - MPS's force: `Σ P A` over the face's wall particles;
//! - the front: each rank's farthest fluid particle with a fluid neighbour on the rank, and the
//!   fluid particles farther than it with none there (spray, or a particle whose neighbours lie
//!   across a cut), which go to every rank in a first round; each rank says whether one of its
//!   fluid particles lies within the radius of each, and the farthest connected one is the
//!   front. The same particles count as in one process, and a maximum has no rounding.
//!
//! The sums run in another order than in one process, so a value may differ from one process's
//! by rounding. SPH's force probe (a pair sum whose solid side only the solid's owner holds
//! current) and a user's probe are not read this way: a set with one gathers the particles to
//! rank 0 ([`ProbeSet::reads_across`]).

use super::{Entry, FrontProbe, Kind, ProbeSet, Reading};
use meshfree_core::measure::surge_front_noting_unconnected;
use meshfree_core::{PointQuery, ProbeContext, Vector};

impl<const D: usize> ProbeSet<D> {
    /// Whether every probe of the set is read from each rank's own particles
    /// ([`sample_across`](Self::sample_across)): all the scene's but SPH's forces, and no
    /// user's.
    pub(crate) fn reads_across(&self) -> bool {
        self.probes.iter().all(|entry| match entry {
            Entry::Scene(p) => {
                !(matches!(p.kind, Kind::Force { .. }) && matches!(p.reading, Reading::Sph { .. }))
            }
            Entry::Front(_) => true,
            Entry::User(_) => false,
        })
    }

    /// Collective over the ranks of a decomposed run: the row of the set's probes from every
    /// rank's own particles (`ctx`, this rank's, cell-sorted). `all_gather` gives every rank's
    /// values in rank order, on every rank; `rank` is this one's. Every rank gets the row.
    /// Only for a set that [`reads_across`](Self::reads_across).
    pub(crate) fn sample_across(
        &mut self,
        ctx: &ProbeContext<'_, f64, D>,
        rank: usize,
        all_gather: &dyn Fn(&[f64]) -> Vec<Vec<f64>>,
        out: &mut [f64],
    ) {
        let candidates = all_gather(&self.front_candidates(ctx));
        let parts = all_gather(&self.parts(ctx, &candidates, rank));
        self.combine(&candidates, &parts, out);
    }

    /// The first round: for each front probe, this rank's fluid particles farther than its
    /// farthest one with a fluid neighbour on the rank and without one themselves, as records
    /// `[probe index, x_0, …, x_{D−1}]`.
    fn front_candidates(&mut self, ctx: &ProbeContext<'_, f64, D>) -> Vec<f64> {
        let p = ctx.particles;
        let positions = p.positions();
        let fluid = |b: usize| p.kinds()[b].is_fluid();
        let mut records = Vec::new();
        for (j, entry) in self.probes.iter_mut().enumerate() {
            let Entry::Front(front) = entry else {
                continue;
            };
            let sign = front.sign();
            let mut lonely = Vec::new();
            let farthest = surge_front_noting_unconnected(
                ctx,
                positions,
                fluid,
                front.axis,
                front.upper,
                |i| lonely.push(i),
            )
            .map(|f| sign * f);
            front.own_farthest = farthest;
            for i in lonely {
                if farthest.is_none_or(|f| sign * positions[i][front.axis] > f) {
                    records.push(j as f64);
                    records.extend(positions[i].iter());
                }
            }
        }
        records
    }

    /// The second round: this rank's part of each probe, in the set's order, given every
    /// rank's front candidates (`candidates[r]`).
    fn parts(
        &self,
        ctx: &ProbeContext<'_, f64, D>,
        candidates: &[Vec<f64>],
        rank: usize,
    ) -> Vec<f64> {
        let mut out = Vec::new();
        for (j, entry) in self.probes.iter().enumerate() {
            match entry {
                Entry::Scene(probe) => {
                    let at = out.len();
                    out.resize(at + probe.part_len(), 0.0);
                    probe.part(ctx, &mut out[at..]);
                }
                Entry::Front(front) => {
                    out.push(front.own_farthest.unwrap_or(f64::NEG_INFINITY));
                    let p = ctx.particles;
                    for (r, records) in candidates.iter().enumerate() {
                        for x in records_of::<D>(records, j) {
                            // A rank's own candidates have no fluid neighbour on it.
                            let mut connected = false;
                            if r != rank {
                                ctx.visit_near_point(p.positions(), &x, &mut |nb| {
                                    connected |= p.kinds()[nb.index].is_fluid();
                                });
                            }
                            out.push(if connected { 1.0 } else { 0.0 });
                        }
                    }
                }
                Entry::User(_) => unreachable!("a set with a user's probe is gathered"),
            }
        }
        out
    }

    /// The row from every rank's candidates and parts (every probe of a set read across has
    /// one column: probe `j` writes `out[j]`).
    fn combine(&self, candidates: &[Vec<f64>], parts: &[Vec<f64>], out: &mut [f64]) {
        let mut at = 0;
        for (j, entry) in self.probes.iter().enumerate() {
            match entry {
                Entry::Scene(probe) => {
                    let len = probe.part_len();
                    let each: Vec<&[f64]> = parts.iter().map(|p| &p[at..at + len]).collect();
                    out[j] = probe.finish(&each);
                    at += len;
                }
                Entry::Front(front) => {
                    let sign = front.sign();
                    let mut farthest = parts
                        .iter()
                        .map(|p| p[at])
                        .fold(f64::NEG_INFINITY, f64::max);
                    let mut flag = at + 1;
                    for records in candidates {
                        for x in records_of::<D>(records, j) {
                            if parts.iter().any(|p| p[flag] != 0.0) {
                                farthest = farthest.max(sign * x[front.axis]);
                            }
                            flag += 1;
                        }
                    }
                    at = flag;
                    out[j] = if farthest == f64::NEG_INFINITY {
                        f64::NAN
                    } else {
                        sign * farthest
                    };
                }
                Entry::User(_) => unreachable!("a set with a user's probe is gathered"),
            }
        }
    }
}

/// The positions of probe `j`'s candidates among `records`.
fn records_of<const D: usize>(
    records: &[f64],
    j: usize,
) -> impl Iterator<Item = Vector<f64, D>> + '_ {
    records
        .chunks_exact(D + 1)
        .filter(move |r| r[0] == j as f64)
        .map(|r| Vector::from_fn(|k, _| r[1 + k]))
}

impl FrontProbe {
    fn sign(&self) -> f64 {
        if self.upper {
            1.0
        } else {
            -1.0
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::spec::Scene;
    use meshfree_core::ParticleSet;

    /// The 2D dam break's column (1 m × 2 m, dp 0.05) with a probe of every kind that reads
    /// across: fronts both ways, a gauge on a cut and a dry one, sensors with both readings on
    /// the left wall and on the floor across a cut, and (MPS) forces on the left wall and floor.
    fn scene(method: &str) -> Scene {
        let forces = if method == "mps" {
            "[[probe]]\ntype = \"force\"\nname = \"Fleft\"\nsolid = \"tank\"\nface = \"-x\"\n\
             [[probe]]\ntype = \"force\"\nname = \"Ffloor\"\nsolid = \"tank\"\nface = \"-z\"\n"
        } else {
            ""
        };
        let mut sensors = String::new();
        for (name, position, normal) in [
            ("Pwall", "[0.0, 0.0, 0.31]", "[1.0, 0.0, 0.0]"),
            ("Pfloor", "[0.5, 0.0, 0.0]", "[0.0, 0.0, 1.0]"),
        ] {
            for (reading, suffix) in [("", "e"), ("reading = \"surface\"\n", "s")] {
                sensors += &format!(
                    "[[probe]]\ntype = \"pressure\"\nname = \"{name}{suffix}\"\n{reading}\
                     position = {position}\nnormal = {normal}\n"
                );
            }
        }
        let text = format!(
            "name = \"across\"\nmethod = \"{method}\"\ndimensions = 2\ndp = 0.05\nt_end = 0.1\n\
             [fluid]\nrho0 = 1000.0\nnu = 0.000001\ngravity = [0.0, 0.0, -9.81]\n\
             [tank]\nmin = [0.0, 0.0, 0.0]\nmax = [4.0, 0.0, 3.0]\nopen_top = true\n\
             [[fluid_block]]\n[fluid_block.shape]\ntype = \"cuboid\"\n\
             min = [0.0, 0.0, 0.0]\nmax = [1.0, 0.0, 2.0]\n\
             [[probe]]\ntype = \"front\"\nname = \"front\"\ntoward = \"+x\"\n\
             [[probe]]\ntype = \"front\"\nname = \"back\"\ntoward = \"-x\"\n\
             [[probe]]\ntype = \"gauge\"\nname = \"H\"\nx = 0.5\ny = 0.0\n\
             [[probe]]\ntype = \"gauge\"\nname = \"Hdry\"\nx = 2.5\ny = 0.0\n{sensors}{forces}"
        );
        Scene::from_toml(&text).unwrap()
    }

    /// The scene's particles, moved off their lattice by a fixed pattern (no two at one
    /// distance from a sensor), with densities and pressures that vary, one fluid particle
    /// moved to 0.12 m beyond the column's edge (its only neighbours across the cut at 1.03 m)
    /// and one to a spray position with none.
    fn particles(scene: &Scene, radius: f64) -> (ParticleSet<f64, 2>, f64) {
        let generated = scene.initial_particles_in::<2>().unwrap();
        let mut p = generated.particles;
        for i in 0..p.len() {
            let s = (i as f64 * 0.618_033_988_7).fract() - 0.5;
            let x = p.positions()[i];
            let depth = 2.0 - x[1];
            if p.kinds()[i].is_fluid() {
                p.positions_mut()[i] += Vector::from([0.004 * s, -0.003 * s]);
            }
            p.densities_mut()[i] *= 1.0 + 1e-3 * s;
            p.pressures_mut()[i] = 9810.0 * depth + 200.0 * s;
        }
        let fluid: Vec<usize> = (0..p.len()).filter(|&i| p.kinds()[i].is_fluid()).collect();
        let edge = fluid
            .iter()
            .map(|&i| p.positions()[i][0])
            .fold(f64::NEG_INFINITY, f64::max);
        let bridge = edge + 0.8 * radius;
        p.positions_mut()[fluid[fluid.len() / 2]] = Vector::from([bridge, 1.0]);
        p.positions_mut()[fluid[fluid.len() / 3]] = Vector::from([3.0, 2.5]);
        (p, bridge)
    }

    /// One rank's particles: those with `lo <= x < hi`.
    fn slab(p: &ParticleSet<f64, 2>, lo: f64, hi: f64) -> ParticleSet<f64, 2> {
        let mut out = ParticleSet::new();
        for i in (0..p.len()).filter(|&i| (lo..hi).contains(&p.positions()[i][0])) {
            out.push_state(p.state(i));
        }
        out
    }

    /// Every probe read across three ranks (cuts at x = 0.5 through the column, the gauge and
    /// the floor sensor, and at 1.03 m between the column and the particle beyond it) equals
    /// its reading over all the particles at once: fronts to the bit (a maximum over the same
    /// particles), the sums within 1e-9 of their size (rounding of sums of a few hundred terms
    /// in another order: ~1e-13). The particle beyond the edge is the front only because a
    /// rank across the cut finds its neighbours.
    #[test]
    fn every_scene_probe_read_across_ranks_equals_its_reading_in_one_process() {
        let radius = 0.15;
        for method in ["sph", "mps"] {
            let scene = scene(method);
            let generated = scene.initial_particles_in::<2>().unwrap();
            let new_set = || ProbeSet::<2>::new(&scene, &generated).unwrap();
            let (all, bridge) = particles(&scene, radius);
            let mut whole = new_set();
            assert!(whole.reads_across(), "{method}");
            let mut expected = vec![0.0; whole.columns().len()];
            whole.sample(&ProbeContext::exhaustive(0.0, &all, radius), &mut expected);

            let cuts = [f64::NEG_INFINITY, 0.5, 1.03, f64::INFINITY];
            let parts: Vec<ParticleSet<f64, 2>> =
                cuts.windows(2).map(|c| slab(&all, c[0], c[1])).collect();
            assert_eq!(parts.iter().map(|p| p.len()).sum::<usize>(), all.len());
            let mut sets: Vec<ProbeSet<2>> = parts.iter().map(|_| new_set()).collect();
            let contexts: Vec<_> = parts
                .iter()
                .map(|p| ProbeContext::exhaustive(0.0, p, radius))
                .collect();
            let candidates: Vec<Vec<f64>> = sets
                .iter_mut()
                .zip(&contexts)
                .map(|(s, ctx)| s.front_candidates(ctx))
                .collect();
            let each: Vec<Vec<f64>> = sets
                .iter()
                .zip(&contexts)
                .enumerate()
                .map(|(r, (s, ctx))| s.parts(ctx, &candidates, r))
                .collect();
            let mut got = vec![0.0; expected.len()];
            sets[0].combine(&candidates, &each, &mut got);

            let columns = whole.columns();
            for ((name, &e), &g) in columns.iter().zip(&expected).zip(&got) {
                if name.starts_with("front") || name.starts_with("back") {
                    assert_eq!(g, e, "{method} {name}");
                } else {
                    assert!(
                        (g - e).abs() <= 1e-9 * e.abs().max(1.0),
                        "{method} {name}: {g} across the ranks, {e} in one"
                    );
                }
            }
            let value =
                |name: &str| expected[columns.iter().position(|c| c.starts_with(name)).unwrap()];
            assert_eq!(
                value("front"),
                bridge,
                "{method}: the bridging particle is the front"
            );
            assert!(value("back") < 0.05, "{method}: {}", value("back"));
            assert!(value("H_") > 1.8 && value("Hdry") == 0.0, "{method}");
            for sensor in ["Pwalle", "Pwalls", "Pfloore", "Pfloors"] {
                assert!(value(sensor) > 1e3, "{method} {sensor}: {}", value(sensor));
            }
            if method == "mps" {
                assert!(value("Fleft").abs() > 1.0 && value("Ffloor").abs() > 1.0);
            }
        }
    }

    /// A set with SPH's force probe or a user's probe is gathered, not read across.
    #[test]
    fn sph_forces_and_users_probes_are_not_read_across() {
        let mut text = scene("sph");
        text.probes.push(crate::spec::ProbeSpec::Force {
            name: "F".into(),
            solid: "tank".into(),
            face: crate::spec::Face::MinX,
            component: None,
        });
        let generated = text.initial_particles_in::<2>().unwrap();
        assert!(!ProbeSet::<2>::new(&text, &generated)
            .unwrap()
            .reads_across());
        let mps = scene("mps");
        let generated = mps.initial_particles_in::<2>().unwrap();
        let mut set = ProbeSet::<2>::new(&mps, &generated).unwrap();
        assert!(set.reads_across());
        struct Count;
        impl meshfree_core::Probe<f64, 2> for Count {
            fn columns(&self) -> Vec<String> {
                vec!["n".into()]
            }
            fn sample(&mut self, ctx: &ProbeContext<'_, f64, 2>, out: &mut [f64]) {
                out[0] = ctx.particles.len() as f64;
            }
        }
        set.push(Box::new(Count));
        assert!(!set.reads_across());
    }
}
