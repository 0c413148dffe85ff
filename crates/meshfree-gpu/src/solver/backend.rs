//! The solver through the core traits: `Solver` and the GPU backend of both setups.

use super::*;

impl Solver<f32, 3> for GpuSphSolver {
    type Error = GpuError;

    fn name(&self) -> &str {
        "SPH (GPU)"
    }

    fn time(&self) -> f32 {
        self.time as f32
    }

    fn steps(&self) -> u64 {
        self.steps
    }

    /// In batches of up to 256 steps per submission ([`GpuSphSolver::advance_to`]).
    fn advance_to(&mut self, target: f32) -> Result<u64, GpuError> {
        GpuSphSolver::advance_to(self, f64::from(target))
    }

    /// In batches of up to 256 steps per submission ([`GpuSphSolver::advance_past`]).
    fn advance_past(&mut self, target: f32) -> Result<u64, GpuError> {
        GpuSphSolver::advance_past(self, f64::from(target))
    }

    fn step(&mut self) -> Result<StepReport<f32>, GpuError> {
        self.run_batch(f64::INFINITY, 1)?;
        Ok(StepReport {
            step: self.steps,
            time: self.time as f32,
            dt: self.dt,
        })
    }

    fn read_state(&mut self, out: &mut ParticleSet<f32, 3>) -> Result<(), GpuError> {
        let removed = self.sync_host()?;
        out.clone_from(&self.host);
        if !removed.is_empty() {
            let mut is_removed = vec![false; out.len()];
            for &i in &removed {
                is_removed[i as usize] = true;
            }
            let (mut kept, gone): (Vec<u32>, Vec<u32>) =
                (0..out.len() as u32).partition(|&i| !is_removed[i as usize]);
            let n_kept = kept.len();
            kept.extend(gone);
            out.reorder(&Permutation::from_order(kept).expect("a partition is a permutation"));
            out.truncate(n_kept);
        }
        Ok(())
    }

    /// Downloads the state (pressures from the densities, Eq. (7)) and sorts the particles
    /// into a cell list of radius `2h` over all of them (kept between calls).
    fn probe_context(&mut self) -> Result<ProbeContext<'_, f32, 3>, GpuError> {
        let mut view = self.probe_view.take().unwrap_or_default();
        let built = (|| {
            // The download sets each pressure from its density (Eq. (7)), as the GPU does.
            self.read_state(&mut view.particles)?;
            let p = &self.params;
            let search = match view.search.as_mut() {
                Some(search) => search,
                None => view.search.insert(
                    CellList::new(p.domain_min, p.domain_max, 2.0 * p.smoothing_length())
                        .map_err(|e| GpuError::Runtime(format!("probe search: {e}")))?,
                ),
            };
            let order = search
                .update(view.particles.positions())
                .map_err(|e| GpuError::Runtime(format!("probe search over the GPU state: {e}")))?;
            view.particles.reorder(order);
            Ok::<(), GpuError>(())
        })();
        let view = self.probe_view.insert(view);
        built?;
        let search = view.search.as_ref().expect("built above");
        Ok(ProbeContext::new(self.time as f32, &view.particles, search))
    }

    fn set_end_time(&mut self, end: Option<f32>) {
        GpuSphSolver::set_end_time(self, end.map(f64::from))
    }

    fn end_time(&self) -> Option<f32> {
        GpuSphSolver::end_time(self).map(|t| t as f32)
    }

    fn escaped(&self) -> usize {
        GpuSphSolver::escaped(self)
    }

    fn warnings(&self) -> &[String] {
        &self.warnings
    }

    fn checkpoint(&mut self) -> Option<&mut dyn Checkpoint> {
        Some(self)
    }
}

/// The GPU backend of the SPH method: builds a [`GpuSphSolver`] from the same particles and
/// [`SphParameters`] as [`meshfree_sph::SphCpuBackend`] (in f32, 3D).
#[derive(Clone, Debug, Default)]
pub struct GpuBackend {
    context: Option<GpuContext>,
}

impl GpuBackend {
    /// A backend on the first adapter found when a solver is built.
    pub fn new() -> Self {
        Self::default()
    }

    /// A backend on an existing device (several solvers can share it).
    pub fn with_context(context: GpuContext) -> Self {
        Self {
            context: Some(context),
        }
    }

    /// The backend's device, or the first adapter found.
    fn device(&self) -> Result<GpuContext, GpuError> {
        match &self.context {
            Some(c) => Ok(c.clone()),
            None => GpuContext::new(),
        }
    }
}

impl meshfree_core::Backend<f32, 3, SphParameters<f32, 3>> for GpuBackend {
    type Solver = GpuSphSolver;
    type Error = GpuError;

    fn name(&self) -> &str {
        "gpu"
    }

    fn build(
        &self,
        particles: ParticleSet<f32, 3>,
        setup: SphParameters<f32, 3>,
    ) -> Result<GpuSphSolver, GpuError> {
        GpuSphSolver::with_context(self.device()?, particles, setup)
    }
}

/// The whole setup: a kernel that gives its WGSL ([`GpuKernel`]; Wendland C2 and C4 do) and
/// the boundary models the GPU runs — [`DynamicBoundary`], [`ModifiedDynamicBoundary`] with the
/// wall's velocity, corrected every stage, the default determinant limit and density floor, or
/// an [`SphWall`] holding either. Anything else is refused, named
/// ([`GpuError::UnsupportedBoundary`], [`GpuError::Unsupported`]).
impl<K: GpuKernel, B: SphBoundary<f32, 3> + 'static>
    meshfree_core::Backend<f32, 3, SphSetup<f32, 3, K, B>> for GpuBackend
{
    type Solver = GpuSphSolver;
    type Error = GpuError;

    fn name(&self) -> &str {
        "gpu"
    }

    fn build(
        &self,
        particles: ParticleSet<f32, 3>,
        setup: SphSetup<f32, 3, K, B>,
    ) -> Result<GpuSphSolver, GpuError> {
        let any: &dyn std::any::Any = &setup.boundary;
        let mdbc = if any.is::<DynamicBoundary>() {
            None
        } else if let Some(m) = any.downcast_ref::<ModifiedDynamicBoundary<f32, 3>>() {
            Some(m)
        } else {
            match any.downcast_ref::<SphWall<f32, 3>>() {
                Some(SphWall::Dynamic(_)) => None,
                Some(SphWall::Modified(m)) => Some(m),
                None => {
                    return Err(GpuError::UnsupportedBoundary {
                        name: setup.boundary.name().to_string(),
                    })
                }
            }
        };
        if let Some(m) = mdbc {
            let refuse = |feature| {
                Err(GpuError::Unsupported {
                    feature,
                    instead: "use the defaults of ModifiedDynamicBoundary (the wall's velocity, \
                              corrected every stage) or the CPU backend",
                })
            };
            if m.slip() != Slip::WallVelocity {
                return refuse("mDBC slip conditions other than the wall's velocity");
            }
            if !m.every_stage() {
                return refuse("mDBC corrected only at the step's first stage");
            }
            if m.determinant_limit() != meshfree_boundary::interpolation::DETERMINANT_LIMIT
                || !m.density_floor()
            {
                return refuse("mDBC with another determinant limit or without the density floor");
            }
        }
        let mut solver =
            GpuSphSolver::with_kernel(self.device()?, particles, setup.params, &setup.kernel)?;
        if let Some(m) = mdbc {
            solver.use_mdbc(m.ghost_offsets_by_id(), m.tension())?;
        }
        Ok(solver)
    }
}
