use std::any::Any;
use std::ops::Range;

use crate::particles::ParticleSet;
use crate::real::{Real, Vector};
use crate::traits::kernel::{KernelFunction, KernelRef};
use crate::traits::neighbour::{Neighbour, PointQuery};

/// A search over the particles `start..end`, with indices local to that block.
#[derive(Clone, Copy)]
struct Block<'a, T: Real, const D: usize> {
    search: &'a dyn PointQuery<T, D>,
    start: usize,
    end: usize,
}

/// How a [`ProbeContext`] finds the particles near a point.
#[derive(Clone, Copy)]
enum Search<'a, T: Real, const D: usize> {
    /// Up to two searches, each over a contiguous block of the particles (SPH keeps one for
    /// its solids and one for its fluid).
    Blocks([Option<Block<'a, T, D>>; 2]),
    /// Every particle is tested (`O(N)` per query): for solvers without a search of their own.
    Exhaustive {
        /// Particles within this distance are visited.
        radius: T,
    },
}

/// What a probe sees when it samples: the time, the particles and a point query over **all**
/// of them (indices into `particles`, whatever search or searches the solver keeps).
///
/// A solver builds it in [`Solver::probe_context`](crate::Solver::probe_context). The context
/// is itself a [`PointQuery`] over `particles.positions()`, so the probe functions of
/// `meshfree-probes` take it as their query.
pub struct ProbeContext<'a, T: Real, const D: usize> {
    /// Simulated time (s).
    pub time: T,
    /// Current particle state.
    pub particles: &'a ParticleSet<T, D>,
    search: Search<'a, T, D>,
    solver: Option<&'a (dyn Any + Send + Sync)>,
    kernel: Option<&'a dyn KernelFunction<T, D>>,
}

impl<'a, T: Real, const D: usize> ProbeContext<'a, T, D> {
    /// A context whose `search` covers every particle of `particles` (built for
    /// `particles.positions()`).
    pub fn new(
        time: T,
        particles: &'a ParticleSet<T, D>,
        search: &'a dyn PointQuery<T, D>,
    ) -> Self {
        let n = particles.len();
        Self {
            time,
            particles,
            search: Search::Blocks([
                Some(Block {
                    search,
                    start: 0,
                    end: n,
                }),
                None,
            ]),
            solver: None,
            kernel: None,
        }
    }

    /// A context over two blocks of the particles, each with its own search (built for the
    /// block's positions, with indices local to the block). The blocks must be disjoint and
    /// within `particles`; together they should cover it.
    ///
    /// # Panics
    /// If a block reaches past the particles (a solver's bookkeeping error, not a user's).
    pub fn with_blocks(
        time: T,
        particles: &'a ParticleSet<T, D>,
        first: (&'a dyn PointQuery<T, D>, Range<usize>),
        second: (&'a dyn PointQuery<T, D>, Range<usize>),
    ) -> Self {
        let n = particles.len();
        assert!(
            first.1.end <= n && second.1.end <= n,
            "probe context: a search block reaches past the {n} particles"
        );
        Self {
            time,
            particles,
            search: Search::Blocks([first, second].map(|(search, range)| {
                Some(Block {
                    search,
                    start: range.start,
                    end: range.end,
                })
            })),
            solver: None,
            kernel: None,
        }
    }

    /// A context that tests every particle against `radius`: `O(N)` per query, for solvers
    /// that keep no search (small or test problems).
    pub fn exhaustive(time: T, particles: &'a ParticleSet<T, D>, radius: T) -> Self {
        Self {
            time,
            particles,
            search: Search::Exhaustive { radius },
            solver: None,
            kernel: None,
        }
    }

    /// Attaches the solver that made the context, so that a probe which needs more than the
    /// particles (the SPH force probe reads which walls may pull) can ask for it with
    /// [`solver`](Self::solver). A solver that wraps another passes on the inner one's context.
    pub fn with_solver(mut self, solver: &'a (dyn Any + Send + Sync)) -> Self {
        self.solver = Some(solver);
        self
    }

    /// Lends the solver's SPH kernel to the probes, so that a probe weighting particles with
    /// a kernel weights them as the solver does ([`kernel`](Self::kernel)).
    pub fn with_kernel(mut self, kernel: &'a dyn KernelFunction<T, D>) -> Self {
        self.kernel = Some(kernel);
        self
    }

    /// The solver's SPH kernel, if it lent one ([`with_kernel`](Self::with_kernel)); the SPH
    /// solvers of this workspace do.
    pub fn kernel(&self) -> Option<KernelRef<'a, T, D>> {
        self.kernel.map(KernelRef)
    }

    /// The solver that made the context, if it attached itself and is an `S`.
    pub fn solver<S: Any>(&self) -> Option<&'a S> {
        self.solver.and_then(|s| s.downcast_ref::<S>())
    }

    /// Calls `visit` for every particle near `point` (`offset = point − x_j`, `index` into
    /// `particles`).
    pub fn for_each_near_point(
        &self,
        point: &Vector<T, D>,
        visit: &mut dyn FnMut(Neighbour<T, D>),
    ) {
        self.visit_near_point(self.particles.positions(), point, visit);
    }
}

impl<T: Real, const D: usize> PointQuery<T, D> for ProbeContext<'_, T, D> {
    /// `positions` must be `particles.positions()` (or the same points in the same order).
    fn visit_near_point(
        &self,
        positions: &[Vector<T, D>],
        point: &Vector<T, D>,
        visit: &mut dyn FnMut(Neighbour<T, D>),
    ) {
        match self.search {
            Search::Blocks(blocks) => {
                for Block { search, start, end } in blocks.into_iter().flatten() {
                    search.visit_near_point(&positions[start..end], point, &mut |mut nb| {
                        nb.index += start;
                        visit(nb)
                    });
                }
            }
            Search::Exhaustive { radius } => {
                for (index, x) in positions.iter().enumerate() {
                    let offset = point - x;
                    let distance = offset.norm();
                    if distance <= radius {
                        visit(Neighbour {
                            index,
                            offset,
                            distance,
                        });
                    }
                }
            }
        }
    }
}

/// A measurement sampled during a run (wave gauge, pressure sensor, force on a face…). Only the
/// probes a scene declares are built, so a run pays for nothing else. The scene's own probes
/// implement it, and a user's probe attaches to a scene run next to them
/// (`meshfree_scene::ProbeSet::push`, then `meshfree_scene::run_engine`).
///
/// # Example
/// ```
/// use meshfree_core::{ParticleKind, ParticleSet, Probe, ProbeContext, Real, Vector};
///
/// /// Highest fluid particle.
/// struct Top;
/// impl<T: Real> Probe<T, 2> for Top {
///     fn columns(&self) -> Vec<String> { vec!["top_m".into()] }
///     fn sample(&mut self, ctx: &ProbeContext<'_, T, 2>, out: &mut [f64]) {
///         let p = ctx.particles;
///         out[0] = p.positions().iter().zip(p.kinds())
///             .filter(|(_, k)| k.is_fluid())
///             .map(|(x, _)| x.y.to_f64())
///             .fold(f64::NAN, f64::max);
///     }
/// }
/// let mut particles = ParticleSet::<f64, 2>::new();
/// particles.push(ParticleKind::Fluid, Vector::from([0.0, 0.25]), 1.0);
/// particles.push(ParticleKind::Boundary, Vector::from([0.0, 0.5]), 1.0);
/// let ctx = ProbeContext::exhaustive(0.0, &particles, 0.1);
/// let mut out = [0.0];
/// Top.sample(&ctx, &mut out);
/// assert_eq!(out, [0.25]);
/// ```
pub trait Probe<T: Real, const D: usize>: Send {
    /// Column names with units (e.g. `H2_m`, `P1_Pa`), one per value written by `sample`.
    fn columns(&self) -> Vec<String>;
    /// Writes one value per column into `out` (`out.len() == columns().len()`).
    fn sample(&mut self, ctx: &ProbeContext<'_, T, D>, out: &mut [f64]);
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::particles::ParticleKind;

    /// A search over one block that reports its own (local) indices.
    struct Exhaustive(f64);
    impl PointQuery<f64, 1> for Exhaustive {
        fn visit_near_point(
            &self,
            positions: &[Vector<f64, 1>],
            point: &Vector<f64, 1>,
            visit: &mut dyn FnMut(Neighbour<f64, 1>),
        ) {
            ProbeContext::<f64, 1>::exhaustive(0.0, &ParticleSet::new(), self.0)
                .visit_near_point(positions, point, visit)
        }
    }

    #[test]
    fn blocks_report_indices_into_all_particles() {
        let mut particles = ParticleSet::<f64, 1>::new();
        for x in [0.0, 1.0, 2.0, 3.0, 4.0] {
            particles.push(ParticleKind::Fluid, Vector::from([x]), 1.0);
        }
        let (a, b) = (Exhaustive(1.5), Exhaustive(1.5));
        let ctx = ProbeContext::with_blocks(0.0, &particles, (&a, 0..2), (&b, 2..5));
        let mut seen = Vec::new();
        ctx.for_each_near_point(&Vector::from([2.0]), &mut |nb| {
            seen.push(nb.index);
            assert_eq!(particles.positions()[nb.index][0] + nb.offset[0], 2.0);
        });
        seen.sort();
        // Exactly the particles within 1.5 of x = 2, with their global indices.
        assert_eq!(seen, [1, 2, 3]);
        let whole = ProbeContext::exhaustive(0.0, &particles, 1.5);
        let mut all = Vec::new();
        whole.for_each_near_point(&Vector::from([2.0]), &mut |nb| all.push(nb.index));
        assert_eq!(all, seen);
    }

    #[test]
    fn the_solver_is_found_by_its_type_only() {
        let particles = ParticleSet::<f64, 1>::new();
        let marker = 7_u32;
        let ctx = ProbeContext::exhaustive(0.0, &particles, 1.0).with_solver(&marker);
        assert_eq!(ctx.solver::<u32>(), Some(&7));
        assert_eq!(ctx.solver::<u64>(), None);
    }
}
