use crate::context::{block_on, GpuContext};
use crate::error::GpuError;
use crate::kernel::GpuKernel;
use crate::status::{self, Status};
use bytemuck::{Pod, Zeroable};
use meshfree_boundary::{ModifiedDynamicBoundary, Slip, SphWall};
use meshfree_core::guard::{GuardAction, WallGuard};
use meshfree_core::motion::LinearMotion;
use meshfree_core::state::{Checkpoint, StateError, StateRecord};
use meshfree_core::Motion;
use meshfree_core::{
    NeighbourSearch, ParticleKind, ParticleSet, Permutation, ProbeContext, Reorder, Solver,
    StepReport, Vector,
};
use meshfree_kernels::WendlandC2;
use meshfree_neighbours::CellList;
use meshfree_sph::operators::PairConstants;
use meshfree_sph::{
    DensityDiffusion, DynamicBoundary, EscapePolicy, Integrator, Power, SolidDensity, SphBoundary,
    SphError, SphParameters, SphSetup, Tension, Viscosity,
};
use wgpu::util::DeviceExt;

const SHADER: &str = include_str!("sph.wgsl");
const WORKGROUP: u32 = 256;
/// Counts scanned per workgroup (`CHUNK` in the shader).
const SCAN_CHUNK: u32 = 1024;
/// Blocks the single-workgroup block scan handles (256 threads × 64 blocks each).
const MAX_SCAN_BLOCKS: u32 = 256 * 64;
/// Storage buffers the step kernels bind at once.
const STORAGE_BUFFERS: u32 = 13;
/// The neighbour grid's cells are this much wider than the support, so that f32 rounding of a
/// cell coordinate never puts a neighbour two cells away.
const CELL_WIDENING: f32 = 1.0 + 1e-4;
/// Steps recorded into one submission at most.
const MAX_BATCH: u32 = 256;
/// The status slots a checkpoint keeps: the two-float clock, the last step, the escape and
/// alive counters (the step count is saved as the host's `u64`).
const SAVED_STATUS: [usize; 5] = [
    status::TIME_HI,
    status::TIME_LO,
    status::DT,
    status::ESCAPED,
    status::FLUID_ALIVE,
];

/// The uniform block of the shader (`Params` in `sph.wgsl`; the layouts match field by field).
#[repr(C)]
#[derive(Clone, Copy, Debug, Pod, Zeroable)]
struct Params {
    n: u32,
    dims: [u32; 3],
    cells: u32,
    scan_len: u32,
    scan_blocks: u32,
    flags: u32,
    domain_lo: [f32; 3],
    diffusion_mode: u32,
    domain_hi: [f32; 3],
    support: f32,
    gravity: [f32; 3],
    h: f32,
    up: [f32; 3],
    eta2: f32,
    series: [f32; 4],
    guard_origin: [f32; 3],
    guard_inv_dp: f32,
    guard_dims: [u32; 3],
    tait_int: u32,
    rho0: f32,
    gamma: f32,
    sound_exponent: f32,
    sound_int: u32,
    c0: f32,
    tait_b: f32,
    viscosity: f32,
    diffusion_coefficient: f32,
    hydrostatic_gz: f32,
    cfl: f32,
    dt_min: f32,
    rho_min: f32,
    density_limit: f32,
    kernel_alpha: f32,
    inv_h: f32,
    inv_gamma: f32,
    reach: u32,
    inv_cell: f32,
    pad: [u32; 2],
    /// Imposed linear motions: `[2k]` velocity and start, `[2k + 1][0]` stop.
    bodies: [[f32; 4]; 2 * MAX_BODIES],
}

const _: () = assert!(std::mem::size_of::<Params>() == 224 + 32 * MAX_BODIES);

/// Moving solids the uniform block has room for.
const MAX_BODIES: usize = 8;
const NO_BODY: u32 = u32::MAX;

const LAMINAR: u32 = 1;
const REMOVE_ESCAPED: u32 = 2;
const DENSITY_GUARD: u32 = 4;
const WALL_GUARD: u32 = 8;
const GUARD_WARN: u32 = 16;
const HYDROSTATIC_SERIES: u32 = 32;
const MDBC: u32 = 64;
const MDBC_TENSION_RESOLVED: u32 = 128;
const MDBC_TENSION_NOWHERE: u32 = 256;

const FLUID: u32 = 0;
const BOUNDARY: u32 = 1;
const DEAD: u32 = 2;

struct Pipelines {
    begin_step: wgpu::ComputePipeline,
    assign_cells: wgpu::ComputePipeline,
    scan_reduce: wgpu::ComputePipeline,
    scan_blocks: wgpu::ComputePipeline,
    scan_apply: wgpu::ComputePipeline,
    scatter: wgpu::ComputePipeline,
    interact_predictor: wgpu::ComputePipeline,
    interact_corrector: wgpu::ComputePipeline,
    time_step: wgpu::ComputePipeline,
    predictor: wgpu::ComputePipeline,
    corrector: wgpu::ComputePipeline,
    locate_density: wgpu::ComputePipeline,
    end_step: wgpu::ComputePipeline,
    mdbc: wgpu::ComputePipeline,
}

struct Buffers {
    params: wgpu::Buffer,
    rates: wgpu::Buffer,
    pair_side: wgpu::Buffer,
    cell_rank: wgpu::Buffer,
    block_sums: wgpu::Buffer,
    wall_bits: wgpu::Buffer,
    /// mDBC ghost offsets by host index (16 bytes under DBC).
    ghost: wgpu::Buffer,
    status: wgpu::Buffer,
    position_density: wgpu::Buffer,
    velocity_mass: wgpu::Buffer,
    info: wgpu::Buffer,
    step_start: wgpu::Buffer,
    cell_start: wgpu::Buffer,
    scratch: wgpu::Buffer,
    status_readback: wgpu::Buffer,
}

/// Weakly-compressible SPH on the GPU (wgpu compute shaders, f32): the physics of
/// [`meshfree_sph::SphSolver`] with the Wendland C2 kernel of Eq. (5), dynamic boundaries and
/// the symplectic integrator, i.e. momentum Eq. (3) with artificial viscosity Eq. (4) (or
/// laminar), continuity with the density diffusion of Eq. (6) (Molteni–Colagrossi, Fourtakas,
/// or none), the Tait equation Eq. (7), and the variable time step of DualSPHysics.
///
/// Every stage rebuilds the cell list on the GPU (cell index and an atomic histogram, an
/// exclusive prefix scan, a scatter that sorts the particle state by cell) and then runs the
/// interaction; a one-thread kernel reduces the time-step criteria. The state stays on the GPU:
/// [`advance_to`](Self::advance_to) records many steps into one submission, the GPU itself
/// stops at the target time or at the first error, and only a 256-byte status comes back per
/// batch. [`read_state`](Solver::read_state) downloads the particles (for probes and snapshots).
///
/// Precision: f32 throughout; the clock is a two-float sum (t_hi + t_lo), so long runs keep
/// their time to ~1e-7 s. Within a cell, particles are ordered by atomic rank, so sums run in an
/// order that may change from run to run: results agree with the f32 CPU solver, and with
/// themselves, to rounding (the tests bound it), not bit for bit.
///
/// Moving solids follow [`LinearMotion`]s evaluated on the GPU ([`set_motion`](Self::set_motion)).
/// Not supported (a clear [`GpuError::Unsupported`] at build): the Verlet integrator and other
/// kernels or boundary models. `cells_per_support` sets the GPU's cells too (2: cells of h,
/// a stencil of 25 rows of 5 cells); `rebuild_interval` and `neighbour_skin` are CPU tuning and
/// are ignored: the GPU rebuilds before every pass.
pub struct GpuSphSolver {
    context: GpuContext,
    params: SphParameters<f32, 3>,
    uniform: Params,
    pipelines: Pipelines,
    layout: wgpu::BindGroupLayout,
    bind_group: wgpu::BindGroup,
    buffers: Buffers,
    /// Imposed motions (evaluated on the GPU), the body of each host particle (empty when
    /// nothing moves) and the host particles' positions at t = 0.
    motions: Vec<LinearMotion<f32, 3>>,
    body_of: Vec<u32>,
    origin: Vec<Vector<f32, 3>>,
    /// The particles as uploaded (their index is the GPU's `info.x`); `read_state` writes into it.
    host: ParticleSet<f32, 3>,
    status: Status,
    time: f64,
    steps: u64,
    dt: f32,
    warnings: Vec<String>,
    neighbour_pipeline: Option<wgpu::ComputePipeline>,
    /// Staging buffer of `read_state`, kept between calls.
    state_staging: Option<wgpu::Buffer>,
    /// mDBC: the ghost offset of each particle by id (empty under DBC).
    ghost_by_id: Vec<Option<Vector<f32, 3>>>,
    /// mDBC: its flags (`MDBC` and the wall tension's), 0 under DBC.
    mdbc_flags: u32,
    /// mDBC: whether each solid, by id (as `ghost_by_id`), may pull the fluid at the last
    /// download (empty when every solid may).
    pulls_by_id: Vec<bool>,
    /// What [`Solver::probe_context`] downloaded and sorted, kept for the next call.
    probe_view: Option<ProbeView>,
    /// The kernel's numbers the uniforms hold, and the shader with its WGSL.
    kernel: KernelShape,
    shader: String,
}

/// What the uniforms take of the kernel (its functions are in the shader).
#[derive(Clone, Copy, Debug)]
struct KernelShape {
    support: f32,
    alpha: f32,
}

/// The downloaded state sorted by cell, with the cell list the probes query.
#[derive(Default)]
struct ProbeView {
    particles: ParticleSet<f32, 3>,
    search: Option<CellList<f32, 3>>,
}

impl GpuSphSolver {
    /// A solver on the first adapter found ([`GpuContext::new`]).
    pub fn new(
        particles: ParticleSet<f32, 3>,
        params: SphParameters<f32, 3>,
    ) -> Result<Self, GpuError> {
        Self::with_context(GpuContext::new()?, particles, params)
    }

    /// A solver on `context` with the Wendland C2 kernel of Eq. (5). Particle densities must be
    /// set, as for the CPU solver.
    pub fn with_context(
        context: GpuContext,
        particles: ParticleSet<f32, 3>,
        params: SphParameters<f32, 3>,
    ) -> Result<Self, GpuError> {
        let kernel = WendlandC2::<f32, 3>::new(params.smoothing_length())?;
        Self::with_kernel(context, particles, params, &kernel)
    }

    /// A solver on `context` with any kernel that provides its WGSL ([`GpuKernel`]); its
    /// smoothing length must be `params.smoothing_length()`, as on the CPU.
    pub fn with_kernel<K: GpuKernel>(
        context: GpuContext,
        particles: ParticleSet<f32, 3>,
        params: SphParameters<f32, 3>,
        kernel: &K,
    ) -> Result<Self, GpuError> {
        params.validate()?;
        let h = params.smoothing_length();
        let kh = kernel.smoothing_length();
        if (kh - h).abs() > 1e-6 * h {
            return Err(GpuError::Sph(meshfree_sph::SphError::Parameter(
                meshfree_core::ParameterError::Invalid {
                    name: "kernel smoothing length",
                    value: f64::from(kh),
                    expected: "the smoothing length h_over_dp · dp of the parameters",
                },
            )));
        }
        if let Integrator::Verlet { .. } = params.integrator {
            return Err(GpuError::Unsupported {
                feature: "the Verlet integrator",
                instead: "use Integrator::Symplectic (the default) or the CPU backend",
            });
        }
        meshfree_sph::check_particles(&particles)?;
        let n = particles.len() as u32;
        let shape = KernelShape {
            support: kernel.support_radius(),
            alpha: kernel.normalisation(),
        };
        let shader = format!("{}\n{SHADER}", kernel.wgsl());
        let (uniform, wall_words) = uniform_block(&params, shape, &particles, &[])?;
        check_limits(&context, &uniform, wall_words.len())?;

        let device = &context.device;
        // Errors of the set-up come back as values, not as wgpu's panicking default handler.
        let out_of_memory = device.push_error_scope(wgpu::ErrorFilter::OutOfMemory);
        let validation = device.push_error_scope(wgpu::ErrorFilter::Validation);
        let module = device.create_shader_module(wgpu::ShaderModuleDescriptor {
            label: Some("meshfree sph"),
            source: wgpu::ShaderSource::Wgsl(shader.as_str().into()),
        });
        let layout = bind_group_layout(device);
        let pipeline_layout = device.create_pipeline_layout(&wgpu::PipelineLayoutDescriptor {
            label: Some("meshfree sph"),
            bind_group_layouts: &[Some(&layout)],
            immediate_size: 0,
        });
        let pipeline = |entry: &str, constants: &[(&str, f64)]| {
            compute_pipeline(device, &pipeline_layout, &module, entry, constants)
        };
        let pipelines = Pipelines {
            begin_step: pipeline("begin_step", &[]),
            assign_cells: pipeline("assign_cells", &[]),
            scan_reduce: pipeline("scan_reduce", &[]),
            scan_blocks: pipeline("scan_blocks", &[]),
            scan_apply: pipeline("scan_apply", &[]),
            scatter: pipeline("scatter", &[]),
            interact_predictor: pipeline("interact", &[("PREDICTOR", 1.0)]),
            interact_corrector: pipeline("interact", &[("PREDICTOR", 0.0)]),
            time_step: pipeline("time_step", &[]),
            predictor: pipeline("predictor", &[]),
            corrector: pipeline("corrector", &[]),
            locate_density: pipeline("locate_density", &[]),
            end_step: pipeline("end_step", &[]),
            mdbc: pipeline("mdbc", &[]),
        };

        let fluid = particles.count_of(ParticleKind::Fluid) as u32;
        let status = Status::initial(fluid);
        let storage = wgpu::BufferUsages::STORAGE
            | wgpu::BufferUsages::COPY_DST
            | wgpu::BufferUsages::COPY_SRC;
        let init = |label: &str, contents: &[u8]| {
            device.create_buffer_init(&wgpu::util::BufferInitDescriptor {
                label: Some(label),
                contents,
                usage: storage,
            })
        };
        let empty = |label: &str, size: u64| {
            device.create_buffer(&wgpu::BufferDescriptor {
                label: Some(label),
                size: size.max(16),
                usage: storage,
                mapped_at_creation: false,
            })
        };
        let vec4_bytes = 16 * n as u64;
        let buffers = Buffers {
            params: device.create_buffer_init(&wgpu::util::BufferInitDescriptor {
                label: Some("params"),
                contents: bytemuck::bytes_of(&uniform),
                usage: wgpu::BufferUsages::UNIFORM | wgpu::BufferUsages::COPY_DST,
            }),
            rates: empty("rates", vec4_bytes),
            pair_side: empty("pair_side", vec4_bytes),
            cell_rank: empty("cell_rank", 8 * n as u64),
            block_sums: empty("block_sums", 4 * uniform.scan_blocks as u64),
            wall_bits: wall_buffer(device, &wall_words),
            ghost: ghost_buffer(device, &[[0.0; 4]]),
            status: init("status", bytemuck::cast_slice(status.slots())),
            position_density: empty("position_density", vec4_bytes),
            velocity_mass: empty("velocity_mass", vec4_bytes),
            info: empty("info", vec4_bytes),
            step_start: empty("step_start", 2 * vec4_bytes),
            cell_start: empty("cell_start", 4 * uniform.scan_len as u64),
            scratch: empty("scratch", 5 * vec4_bytes),
            status_readback: device.create_buffer(&wgpu::BufferDescriptor {
                label: Some("status readback"),
                size: status::BYTES,
                usage: wgpu::BufferUsages::MAP_READ | wgpu::BufferUsages::COPY_DST,
                mapped_at_creation: false,
            }),
        };
        let bind_group = bind_group(device, &layout, &buffers);
        if let Some(e) = block_on(validation.pop()) {
            return Err(GpuError::Runtime(format!(
                "setting up the SPH kernels: {e}"
            )));
        }
        if let Some(e) = block_on(out_of_memory.pop()) {
            return Err(GpuError::Runtime(format!(
                "out of GPU memory for {n} particles (about {} MB): {e}",
                (200 * n as u64) >> 20
            )));
        }
        let solver = Self {
            context,
            params,
            uniform,
            pipelines,
            layout,
            bind_group,
            buffers,
            motions: Vec::new(),
            body_of: Vec::new(),
            origin: Vec::new(),
            host: particles,
            status,
            time: 0.0,
            steps: 0,
            dt: 0.0,
            warnings: Vec::new(),
            neighbour_pipeline: None,
            state_staging: None,
            ghost_by_id: Vec::new(),
            mdbc_flags: 0,
            pulls_by_id: Vec::new(),
            probe_view: None,
            kernel: shape,
            shader,
        };
        solver.upload_state();
        Ok(solver)
    }

    /// The device the solver runs on.
    pub fn context(&self) -> &GpuContext {
        &self.context
    }

    /// The parameters the solver runs with.
    pub fn parameters(&self) -> &SphParameters<f32, 3> {
        &self.params
    }

    /// Simulated time (s), as the GPU's two-float clock holds it.
    pub fn time_f64(&self) -> f64 {
        self.time
    }

    /// Steps taken.
    pub fn steps(&self) -> u64 {
        self.steps
    }

    /// The last time step (s); 0 before the first step.
    pub fn last_dt(&self) -> f32 {
        self.dt
    }

    /// Particles removed because they left the domain (with [`EscapePolicy::Remove`]).
    pub fn escaped(&self) -> usize {
        self.status.get(status::ESCAPED) as usize
    }

    /// Particles still simulated (all minus the removed ones).
    pub fn len(&self) -> usize {
        self.host.len() - self.escaped()
    }

    /// Whether no particle is left.
    pub fn is_empty(&self) -> bool {
        self.len() == 0
    }

    /// Warnings of guards that tripped under [`GuardAction::Warn`] (the first of each batch,
    /// with how many more the batch had; at most 100 are kept).
    pub fn warnings(&self) -> &[String] {
        &self.warnings
    }

    /// Advances until the simulated time reaches `t_end` (or the first error), recording up to
    /// 256 steps per submission and reading back only the status between submissions. Returns
    /// the number of steps taken.
    pub fn advance_to(&mut self, t_end: f64) -> Result<u64, GpuError> {
        let first = self.steps;
        while self.time < t_end {
            let remaining = if self.dt > 0.0 {
                ((t_end - self.time) / self.dt as f64).ceil() as u32 + 1
            } else {
                1
            };
            let done = self.run_batch(t_end, remaining.clamp(1, MAX_BATCH))?;
            if done == 0 {
                // The two-float clock reads t_end to within the f32 rounding of the target
                // (< 1e-15 s): the host clock takes t_end, so callers looping on
                // `time() < t_end` stop.
                self.time = self.time.max(t_end);
                break;
            }
        }
        Ok(self.steps - first)
    }

    /// Makes the solid particles with the given ids follow `motion` (a gate, a piston): from
    /// then on their position is `x(0) + motion.displacement(t)` and their velocity
    /// `motion.velocity(t)`, evaluated on the GPU at every stage, as
    /// [`meshfree_sph::SphSolver::set_motion`] does. Up to 8 bodies; set them before the first
    /// step. Returns how many particles move.
    pub fn set_motion(
        &mut self,
        ids: &[u32],
        motion: LinearMotion<f32, 3>,
    ) -> Result<usize, GpuError> {
        if self.steps > 0 {
            return Err(GpuError::Unsupported {
                feature: "set_motion after the first step",
                instead: "set every motion before the first step",
            });
        }
        if self.motions.len() >= MAX_BODIES {
            return Err(GpuError::TooLarge {
                what: "moving solids (bodies of set_motion)",
                needed: self.motions.len() as u64 + 1,
                limit: MAX_BODIES as u64,
            });
        }
        // The GPU may have permuted the state (neighbour_ids sorts it): bring the host copy up.
        self.sync_host()?;
        let t = self.time as f32;
        let body = self.motions.len() as u32;
        meshfree_core::motion::assign_motion(
            &self.host,
            ids,
            body,
            motion.displacement(t),
            &mut self.body_of,
            &mut self.origin,
        )
        .map_err(|(particle, reason)| SphError::InvalidParticle {
            particle,
            reason: reason.to_string(),
        })?;
        self.motions.push(motion);
        let p = self.host.split_mut();
        for i in 0..self.body_of.len() {
            if self.body_of[i] == body {
                p.position[i] = self.origin[i] + motion.displacement(t);
                p.velocity[i] = motion.velocity(t);
            }
        }
        let (mut uniform, wall_words) =
            uniform_block(&self.params, self.kernel, &self.host, &self.body_of)?;
        for (k, m) in self.motions.iter().enumerate() {
            uniform.bodies[2 * k] = [m.velocity.x, m.velocity.y, m.velocity.z, m.start];
            uniform.bodies[2 * k + 1] = [m.stop, 0.0, 0.0, 0.0];
        }
        uniform.flags |= self.mdbc_flags;
        self.uniform = uniform;
        let device = &self.context.device;
        self.buffers.wall_bits = wall_buffer(device, &wall_words);
        self.bind_group = bind_group(device, &self.layout, &self.buffers);
        self.upload_state();
        Ok(ids.len())
    }

    /// Runs modified dynamic boundaries (mDBC, English et al. 2022) instead of DBC, with the
    /// ghost offset `x_g − x` of each solid particle by id (`None`: no ghost node, the particle
    /// holds ρ0), as [`meshfree_sph::ModifiedDynamicBoundary`] computes on the CPU with the
    /// wall's velocity, densities kept ≥ ρ0, a correction before every interaction and the
    /// wall `tension` given: a `mdbc` kernel sets the boundary densities before every
    /// interaction, and they are no longer integrated. Set it before the first step. Errors
    /// name a solid particle without an entry.
    pub fn use_mdbc(
        &mut self,
        ghost_offsets_by_id: &[Option<Vector<f32, 3>>],
        tension: Tension,
    ) -> Result<(), GpuError> {
        if self.steps > 0 {
            return Err(GpuError::Unsupported {
                feature: "use_mdbc after the first step",
                instead: "choose the boundary model before the first step",
            });
        }
        self.sync_host()?;
        for i in 0..self.host.len() {
            let id = self.host.ids()[i];
            if !self.host.kinds()[i].is_fluid() && ghost_offsets_by_id.len() <= id as usize {
                return Err(SphError::InvalidParticle {
                    particle: id,
                    reason: "mDBC has no ghost node for this solid particle".into(),
                }
                .into());
            }
        }
        self.ghost_by_id = ghost_offsets_by_id.to_vec();
        self.mdbc_flags = MDBC
            | match tension {
                Tension::Everywhere => 0,
                Tension::WhereResolved => MDBC_TENSION_RESOLVED,
                Tension::Nowhere => MDBC_TENSION_NOWHERE,
            };
        self.uniform.flags |= self.mdbc_flags;
        self.pulls_by_id = match tension {
            Tension::Everywhere => Vec::new(),
            _ => vec![true; self.ghost_by_id.len()],
        };
        let device = &self.context.device;
        self.buffers.ghost = ghost_buffer(device, &self.ghost_entries());
        self.bind_group = bind_group(device, &self.layout, &self.buffers);
        self.upload_state();
        Ok(())
    }

    /// The ghost offsets in host order (the GPU's `info.x`), `w = 1` where there is one.
    fn ghost_entries(&self) -> Vec<[f32; 4]> {
        let h = &self.host;
        (0..h.len())
            .map(|i| match self.ghost_by_id.get(h.ids()[i] as usize) {
                Some(Some(o)) if !h.kinds()[i].is_fluid() => [o.x, o.y, o.z, 1.0],
                _ => [0.0; 4],
            })
            .collect()
    }

    /// Whether each solid particle, by id, may pull the fluid (a negative `p_a + p_b`) at the
    /// last download ([`read_state`](meshfree_core::Solver::read_state)); empty when every solid
    /// may (DBC, or mDBC with [`Tension::Everywhere`]).
    pub fn pulls_by_id(&self) -> &[bool] {
        &self.pulls_by_id
    }

    /// Whether the solver runs mDBC ([`use_mdbc`](Self::use_mdbc)).
    pub fn runs_mdbc(&self) -> bool {
        self.uniform.flags & MDBC != 0
    }

    /// Writes the uniform block and the host copy of the state (in host order) to the GPU.
    fn upload_state(&self) {
        let h = &self.host;
        let n = h.len();
        let queue = &self.context.queue;
        let body = |i: usize| self.body_of.get(i).copied().unwrap_or(NO_BODY);
        let xr: Vec<[f32; 4]> = (0..n)
            .map(|i| {
                let x = h.positions()[i];
                [x.x, x.y, x.z, h.densities()[i]]
            })
            .collect();
        let vm: Vec<[f32; 4]> = (0..n)
            .map(|i| {
                let v = h.velocities()[i];
                [v.x, v.y, v.z, h.masses()[i]]
            })
            .collect();
        let info: Vec<[u32; 4]> = (0..n)
            .map(|i| {
                let kind = if h.kinds()[i].is_fluid() {
                    FLUID
                } else {
                    BOUNDARY
                };
                [i as u32, kind, body(i), 0]
            })
            .collect();
        // The second block of step_start holds the t = 0 position of moving solids.
        let mut start = vec![[0.0f32; 4]; 2 * n];
        for i in 0..n {
            if body(i) != NO_BODY {
                let o = self.origin[i];
                start[n + i] = [o.x, o.y, o.z, 0.0];
            }
        }
        queue.write_buffer(&self.buffers.params, 0, bytemuck::bytes_of(&self.uniform));
        queue.write_buffer(&self.buffers.position_density, 0, bytemuck::cast_slice(&xr));
        queue.write_buffer(&self.buffers.velocity_mass, 0, bytemuck::cast_slice(&vm));
        queue.write_buffer(&self.buffers.info, 0, bytemuck::cast_slice(&info));
        queue.write_buffer(&self.buffers.step_start, 0, bytemuck::cast_slice(&start));
        if !self.ghost_by_id.is_empty() {
            let entries = self.ghost_entries();
            queue.write_buffer(&self.buffers.ghost, 0, bytemuck::cast_slice(&entries));
        }
    }

    /// Makes no step pass `end` (s): the step that would is shortened on the device to land on
    /// it (to the two-float clock's rounding, ~1e-15 s). `None` lets steps run past any time.
    pub fn set_end_time(&mut self, end: Option<f64>) {
        let end = end.unwrap_or(f32::MAX as f64).min(f32::MAX as f64);
        let hi = end as f32;
        self.status.set(status::END_HI, hi.to_bits());
        self.status
            .set(status::END_LO, ((end - hi as f64) as f32).to_bits());
    }

    /// Runs at most `budget` steps, stopping on the GPU once the time reaches `target`.
    fn run_batch(&mut self, target: f64, budget: u32) -> Result<u32, GpuError> {
        let target = target.min(f32::MAX as f64);
        let target_hi = target as f32;
        let target_lo = (target - target_hi as f64) as f32;
        self.status.start_batch(target_hi, target_lo, budget);
        let queue = &self.context.queue;
        queue.write_buffer(
            &self.buffers.status,
            0,
            bytemuck::cast_slice(self.status.slots()),
        );
        let mut encoder =
            self.context
                .device
                .create_command_encoder(&wgpu::CommandEncoderDescriptor {
                    label: Some("steps"),
                });
        for _ in 0..budget {
            self.encode_step(&mut encoder);
        }
        encoder.copy_buffer_to_buffer(
            &self.buffers.status,
            0,
            &self.buffers.status_readback,
            0,
            status::BYTES,
        );
        queue.submit([encoder.finish()]);
        self.status = self.map_read(
            &self.buffers.status_readback,
            status::BYTES,
            Status::from_bytes,
        )?;
        let done = self.status.get(status::BATCH_STEPS);
        self.steps = self.status.get(status::STEPS) as u64;
        self.time =
            self.status.f32(status::TIME_HI) as f64 + self.status.f32(status::TIME_LO) as f64;
        if done > 0 {
            self.dt = self.status.f32(status::DT);
        }
        self.collect_warnings();
        if let Some(e) = self.status.error(&self.host, &self.params) {
            return Err(GpuError::Sph(e));
        }
        if self.status.get(status::FLUID_ALIVE) == 0 {
            return Err(GpuError::Sph(SphError::AllFluidEscaped {
                step: self.steps,
            }));
        }
        Ok(done)
    }

    fn collect_warnings(&mut self) {
        let count = self.status.get(status::WARN_COUNT);
        if count == 0 || self.warnings.len() >= GuardAction::MAX_WARNINGS {
            return;
        }
        if let Some(e) = self.status.warning(&self.host, &self.params) {
            let more = if count > 1 {
                format!(" (and {} more in the same batch of steps)", count - 1)
            } else {
                String::new()
            };
            self.warnings.push(format!("{e}{more}"));
        }
    }

    fn dispatch(pass: &mut wgpu::ComputePass<'_>, pipeline: &wgpu::ComputePipeline, groups: u32) {
        pass.set_pipeline(pipeline);
        pass.dispatch_workgroups(groups, 1, 1);
    }

    /// The cell-list build of one stage: histogram, scan, scatter into cell order, copy back.
    fn encode_sort(&self, encoder: &mut wgpu::CommandEncoder) {
        let u = &self.uniform;
        let groups = u.n.div_ceil(WORKGROUP);
        encoder.clear_buffer(&self.buffers.cell_start, 0, None);
        {
            let mut pass = encoder.begin_compute_pass(&wgpu::ComputePassDescriptor {
                label: Some("sort"),
                timestamp_writes: None,
            });
            pass.set_bind_group(0, &self.bind_group, &[]);
            let p = &self.pipelines;
            Self::dispatch(&mut pass, &p.assign_cells, groups);
            Self::dispatch(&mut pass, &p.scan_reduce, u.scan_blocks);
            Self::dispatch(&mut pass, &p.scan_blocks, 1);
            Self::dispatch(&mut pass, &p.scan_apply, u.scan_blocks);
            Self::dispatch(&mut pass, &p.scatter, groups);
        }
        let block = 16 * u.n as u64;
        let b = &self.buffers;
        encoder.copy_buffer_to_buffer(&b.scratch, 0, &b.position_density, 0, block);
        encoder.copy_buffer_to_buffer(&b.scratch, block, &b.velocity_mass, 0, block);
        encoder.copy_buffer_to_buffer(&b.scratch, 2 * block, &b.info, 0, block);
        encoder.copy_buffer_to_buffer(&b.scratch, 3 * block, &b.step_start, 0, 2 * block);
    }

    fn encode_step(&self, encoder: &mut wgpu::CommandEncoder) {
        let groups = self.uniform.n.div_ceil(WORKGROUP);
        let p = &self.pipelines;
        let pass = |encoder: &mut wgpu::CommandEncoder,
                    kernels: &[(&wgpu::ComputePipeline, u32)]| {
            let mut pass = encoder.begin_compute_pass(&wgpu::ComputePassDescriptor {
                label: Some("step"),
                timestamp_writes: None,
            });
            pass.set_bind_group(0, &self.bind_group, &[]);
            for &(pipeline, g) in kernels {
                Self::dispatch(&mut pass, pipeline, g);
            }
        };
        pass(encoder, &[(&p.begin_step, 1)]);
        self.encode_sort(encoder);
        let mdbc = self.runs_mdbc();
        let mut first: Vec<(&wgpu::ComputePipeline, u32)> = Vec::with_capacity(4);
        if mdbc {
            first.push((&p.mdbc, groups));
        }
        first.extend([
            (&p.interact_predictor, groups),
            (&p.time_step, 1),
            (&p.predictor, groups),
        ]);
        pass(encoder, &first);
        self.encode_sort(encoder);
        let mut last: Vec<(&wgpu::ComputePipeline, u32)> = Vec::with_capacity(5);
        if mdbc {
            last.push((&p.mdbc, groups));
        }
        last.extend([(&p.interact_corrector, groups), (&p.corrector, groups)]);
        if self.uniform.flags & DENSITY_GUARD != 0 {
            last.push((&p.locate_density, groups));
        }
        last.push((&p.end_step, 1));
        pass(encoder, &last);
    }

    /// Maps the first `size` bytes of a `MAP_READ` buffer once the queue is done and hands them
    /// to `read`.
    fn map_read<R>(
        &self,
        buffer: &wgpu::Buffer,
        size: u64,
        read: impl FnOnce(&[u8]) -> R,
    ) -> Result<R, GpuError> {
        let slice = buffer.slice(0..size);
        let (sender, receiver) = std::sync::mpsc::channel();
        slice.map_async(wgpu::MapMode::Read, move |r| {
            let _ = sender.send(r);
        });
        self.context
            .device
            .poll(wgpu::PollType::wait_indefinitely())
            .map_err(|e| GpuError::Runtime(e.to_string()))?;
        receiver
            .recv()
            .map_err(|e| GpuError::Runtime(e.to_string()))?
            .map_err(|e| GpuError::Runtime(e.to_string()))?;
        let result = {
            let view = slice
                .get_mapped_range()
                .map_err(|e| GpuError::Runtime(e.to_string()))?;
            read(&view)
        };
        buffer.unmap();
        Ok(result)
    }

    /// A `MAP_READ` buffer of `size` bytes.
    fn staging_buffer(&self, size: u64) -> wgpu::Buffer {
        self.context.device.create_buffer(&wgpu::BufferDescriptor {
            label: Some("download"),
            size,
            usage: wgpu::BufferUsages::MAP_READ | wgpu::BufferUsages::COPY_DST,
            mapped_at_creation: false,
        })
    }

    /// Copies `sources` (whole buffers, in order) into `staging` and hands their bytes to
    /// `read`, one slice per source.
    fn download<R>(
        &self,
        sources: &[&wgpu::Buffer],
        staging: &wgpu::Buffer,
        read: impl FnOnce(&[&[u8]]) -> R,
    ) -> Result<R, GpuError> {
        let mut encoder =
            self.context
                .device
                .create_command_encoder(&wgpu::CommandEncoderDescriptor {
                    label: Some("download"),
                });
        let mut offsets = Vec::with_capacity(sources.len() + 1);
        let mut offset = 0;
        for source in sources {
            offsets.push(offset as usize);
            encoder.copy_buffer_to_buffer(source, 0, staging, offset, source.size());
            offset += source.size();
        }
        offsets.push(offset as usize);
        self.context.queue.submit([encoder.finish()]);
        self.map_read(staging, offset, |bytes| {
            let parts: Vec<&[u8]> = offsets.windows(2).map(|w| &bytes[w[0]..w[1]]).collect();
            read(&parts)
        })
    }

    /// Downloads the state into the host copy; returns the host indices of removed particles.
    fn sync_host(&mut self) -> Result<Vec<u32>, GpuError> {
        let n = self.uniform.n as usize;
        let staging = match self.state_staging.take() {
            Some(b) => b,
            None => self.staging_buffer(48 * n as u64),
        };
        let mut host = std::mem::take(&mut self.host);
        let mut pulls_by_id = std::mem::take(&mut self.pulls_by_id);
        let power = Power::new(self.params.gamma);
        let (rho0, b) = (self.params.rho0, self.params.tait_stiffness());
        let sources = [
            &self.buffers.position_density,
            &self.buffers.velocity_mass,
            &self.buffers.info,
        ];
        let removed = self.download(&sources, &staging, |parts| {
            let xr: &[[f32; 4]] = bytemuck::cast_slice(&parts[0][..16 * n]);
            let vm: &[[f32; 4]] = bytemuck::cast_slice(&parts[1][..16 * n]);
            let info: &[[u32; 4]] = bytemuck::cast_slice(&parts[2][..16 * n]);
            let mut removed = Vec::new();
            let p = host.split_mut();
            for k in 0..n {
                let i = info[k][0] as usize;
                p.position[i] = Vector::from([xr[k][0], xr[k][1], xr[k][2]]);
                p.velocity[i] = Vector::from([vm[k][0], vm[k][1], vm[k][2]]);
                p.density[i] = xr[k][3];
                p.pressure[i] = b * (power.of(xr[k][3] / rho0) - 1.0);
                if info[k][1] == DEAD {
                    removed.push(i as u32);
                }
                if !pulls_by_id.is_empty() && info[k][1] == BOUNDARY {
                    pulls_by_id[p.id[i] as usize] = info[k][3] == 0;
                }
            }
            removed
        });
        self.host = host;
        self.pulls_by_id = pulls_by_id;
        self.state_staging = Some(staging);
        removed
    }

    /// The neighbour lists of the cell list that the GPU builds (ids of the particles within
    /// the support, sorted, for each particle in the order of the initial set): what the
    /// interaction pass visits. For tests and diagnostics; it builds its pipeline on first use.
    pub fn neighbour_ids(&mut self, max_per_particle: u32) -> Result<Vec<Vec<u32>>, GpuError> {
        let device = &self.context.device;
        let n = self.uniform.n;
        if self.neighbour_pipeline.is_none() {
            let module = device.create_shader_module(wgpu::ShaderModuleDescriptor {
                label: Some("meshfree sph neighbours"),
                source: wgpu::ShaderSource::Wgsl(self.shader.as_str().into()),
            });
            let main = bind_group_layout(device);
            let out = device.create_bind_group_layout(&wgpu::BindGroupLayoutDescriptor {
                label: Some("neighbour out"),
                entries: &[storage_entry(0, false)],
            });
            let layout = device.create_pipeline_layout(&wgpu::PipelineLayoutDescriptor {
                label: Some("neighbours"),
                bind_group_layouts: &[Some(&main), Some(&out)],
                immediate_size: 0,
            });
            self.neighbour_pipeline = Some(compute_pipeline(
                device,
                &layout,
                &module,
                "list_neighbours",
                &[("MAX_NEIGHBOURS", max_per_particle as f64)],
            ));
        }
        let pipeline = self.neighbour_pipeline.as_ref().expect("built above");
        let size = 4 * (n as u64 + n as u64 * max_per_particle as u64);
        let out = device.create_buffer(&wgpu::BufferDescriptor {
            label: Some("neighbour out"),
            size,
            usage: wgpu::BufferUsages::STORAGE | wgpu::BufferUsages::COPY_SRC,
            mapped_at_creation: false,
        });
        let out_group = device.create_bind_group(&wgpu::BindGroupDescriptor {
            label: Some("neighbour out"),
            layout: &pipeline.get_bind_group_layout(1),
            entries: &[wgpu::BindGroupEntry {
                binding: 0,
                resource: out.as_entire_binding(),
            }],
        });
        // A sort needs an active step flag; nothing else runs, so the state is only permuted.
        let mut status = self.status.clone();
        status.set(status::ACTIVE, 1);
        self.context.queue.write_buffer(
            &self.buffers.status,
            0,
            bytemuck::cast_slice(status.slots()),
        );
        let mut encoder = device.create_command_encoder(&wgpu::CommandEncoderDescriptor {
            label: Some("neighbours"),
        });
        self.encode_sort(&mut encoder);
        {
            let mut pass = encoder.begin_compute_pass(&wgpu::ComputePassDescriptor {
                label: Some("neighbours"),
                timestamp_writes: None,
            });
            pass.set_bind_group(0, &self.bind_group, &[]);
            pass.set_bind_group(1, &out_group, &[]);
            pass.set_pipeline(pipeline);
            pass.dispatch_workgroups(n.div_ceil(WORKGROUP), 1, 1);
        }
        self.context.queue.submit([encoder.finish()]);
        self.context.queue.write_buffer(
            &self.buffers.status,
            0,
            bytemuck::cast_slice(self.status.slots()),
        );
        let staging = self.staging_buffer(out.size() + self.buffers.info.size());
        let ids = self.host.ids();
        let lists = self.download(&[&out, &self.buffers.info], &staging, |parts| {
            let words: &[u32] = bytemuck::cast_slice(parts[0]);
            let info: &[[u32; 4]] = bytemuck::cast_slice(&parts[1][..16 * n as usize]);
            let mut lists = vec![Vec::new(); n as usize];
            for slot in 0..n as usize {
                let count = words[slot];
                if count > max_per_particle {
                    return Err(GpuError::TooLarge {
                        what: "neighbour list of the diagnostic (max_per_particle)",
                        needed: count as u64,
                        limit: max_per_particle as u64,
                    });
                }
                let base = n as usize + slot * max_per_particle as usize;
                let mut list: Vec<u32> = words[base..base + count as usize]
                    .iter()
                    .map(|&h| ids[h as usize])
                    .collect();
                list.sort_unstable();
                lists[info[slot][0] as usize] = list;
            }
            Ok(lists)
        })??;
        Ok(lists)
    }
}

impl std::fmt::Debug for GpuSphSolver {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("GpuSphSolver")
            .field("adapter", &self.context.description())
            .field("particles", &self.len())
            .field("time", &self.time)
            .field("steps", &self.steps)
            .finish()
    }
}

/// Checkpoints: [`save_state`](Checkpoint::save_state) downloads the state first; what the
/// set-up derives (motions, mDBC ghost nodes, the uniform block) is built again by whoever
/// builds the solver that [`restore_state`](Checkpoint::restore_state) is called on.
impl Checkpoint for GpuSphSolver {
    /// Saves the state (downloaded first) into `record`: the particles in host order, the
    /// removed ones, the two-float clock, the step and escape counters, the warnings. What
    /// the set-up derives (motions, mDBC ghost nodes, the uniform block) is built again by
    /// whoever builds the solver that [`restore_state`](Checkpoint::restore_state) is called on.
    fn save_state(&mut self, record: &mut StateRecord) -> Result<(), StateError> {
        let removed = self.sync_host().map_err(|e| StateError::Unavailable {
            reason: e.to_string(),
        })?;
        record.put_solver("sph-gpu");
        record.put_particles("particles", &self.host);
        record.put_u32s("removed", removed);
        record.put_u32s(
            "status",
            SAVED_STATUS.map(|slot| self.status.get(slot)).to_vec(),
        );
        record.put_f64("time", self.time);
        record.put_u64("steps", self.steps);
        record.put_lines("warnings", &self.warnings);
        Ok(())
    }

    /// Replaces the state by one [`save_state`](Checkpoint::save_state) wrote from a solver built the
    /// same way. The device order starts as the host order (the next step sorts it), so a
    /// restored run agrees with an uninterrupted one to f32 rounding, as two GPU runs do.
    fn restore_state(&mut self, record: &StateRecord) -> Result<(), StateError> {
        record.expect_solver("sph-gpu")?;
        let particles: ParticleSet<f32, 3> = record.particles("particles")?;
        if particles.ids() != self.host.ids() || particles.kinds() != self.host.kinds() {
            return Err(StateError::Mismatch {
                reason: format!(
                    "{} particles saved, {} here, or in another order or of other kinds",
                    particles.len(),
                    self.host.len()
                ),
            });
        }
        let removed = record.u32s("removed")?;
        if removed.iter().any(|&i| i as usize >= particles.len()) {
            return Err(StateError::Corrupt {
                reason: "a removed particle beyond the particle count".into(),
            });
        }
        let slots = record.u32s("status")?;
        meshfree_core::state::check_length("status", SAVED_STATUS.len(), slots.len())?;
        self.host = particles;
        self.upload_state();
        let body = |i: usize| self.body_of.get(i).copied().unwrap_or(NO_BODY);
        for &i in removed {
            let entry = [i, DEAD, body(i as usize), 0];
            self.context.queue.write_buffer(
                &self.buffers.info,
                16 * i as u64,
                bytemuck::cast_slice(&entry),
            );
        }
        for (&slot, &value) in SAVED_STATUS.iter().zip(slots) {
            self.status.set(slot, value);
        }
        self.time = record.f64("time")?;
        self.steps = record.u64("steps")?;
        self.status.set(status::STEPS, self.steps as u32);
        self.dt = self.status.f32(status::DT);
        self.probe_view = None;
        self.warnings = record.lines("warnings")?;
        Ok(())
    }
}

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

    /// Downloads the state, sets each pressure from its density (Eq. (6)) and sorts the
    /// particles into a cell list of radius `2h` over all of them (kept between calls).
    fn probe_context(&mut self) -> Result<ProbeContext<'_, f32, 3>, GpuError> {
        let mut view = self.probe_view.take().unwrap_or_default();
        let built = (|| {
            self.read_state(&mut view.particles)?;
            let p = &self.params;
            for i in 0..view.particles.len() {
                let rho = view.particles.densities()[i];
                view.particles.pressures_mut()[i] = p.pressure(rho);
            }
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
        setup: &SphParameters<f32, 3>,
    ) -> Result<GpuSphSolver, GpuError> {
        let context = match &self.context {
            Some(c) => c.clone(),
            None => GpuContext::new()?,
        };
        GpuSphSolver::with_context(context, particles, setup.clone())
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
        setup: &SphSetup<f32, 3, K, B>,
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
        let context = match &self.context {
            Some(c) => c.clone(),
            None => GpuContext::new()?,
        };
        let mut solver =
            GpuSphSolver::with_kernel(context, particles, setup.params.clone(), &setup.kernel)?;
        if let Some(m) = mdbc {
            solver.use_mdbc(m.ghost_offsets_by_id(), m.tension())?;
        }
        Ok(solver)
    }
}

/// The shader's constants, computed in f32 exactly as the CPU solver computes its own, and the
/// wall-guard bits.
fn uniform_block(
    params: &SphParameters<f32, 3>,
    kernel: KernelShape,
    particles: &ParticleSet<f32, 3>,
    body_of: &[u32],
) -> Result<(Params, Vec<u32>), GpuError> {
    let n = particles.len() as u32;
    let h = params.smoothing_length();
    let support = kernel.support;
    let reach = params.cells_per_support;
    let cell = support * CELL_WIDENING / reach as f32;
    let (lo, hi) = (params.domain_min, params.domain_max);
    let mut dims = [0u32; 3];
    let mut cells = 1u64;
    for k in 0..3 {
        let interior = (((hi[k] - lo[k]) / cell).ceil() as u64).max(1);
        let with_ghosts = interior + 2 * reach as u64;
        dims[k] = with_ghosts.min(u32::MAX as u64) as u32;
        cells = cells.saturating_mul(with_ghosts);
    }
    let scan_len = cells + 2;
    let scan_blocks = scan_len.div_ceil(SCAN_CHUNK as u64);
    if scan_blocks > MAX_SCAN_BLOCKS as u64 {
        return Err(GpuError::TooLarge {
            what: "cells of the neighbour grid over the domain (domain_min..domain_max)",
            needed: cells,
            limit: (MAX_SCAN_BLOCKS as u64) * SCAN_CHUNK as u64 - 2,
        });
    }
    // The constants the CPU's pair law uses, from the same place.
    let c = PairConstants::with_support(params, support);
    let mut flags = 0;
    let viscosity = match params.viscosity {
        Viscosity::Artificial { alpha } => alpha,
        Viscosity::Laminar { nu } => {
            flags |= LAMINAR;
            nu
        }
    };
    let diffusion_mode = match params.density_diffusion {
        DensityDiffusion::None => 0,
        DensityDiffusion::MolteniColagrossi { .. } => 1,
        DensityDiffusion::Fourtakas { .. } => 2,
        DensityDiffusion::FourtakasFull { .. } => 3,
    };
    if params.escape == EscapePolicy::Remove {
        flags |= REMOVE_ESCAPED;
    }
    let density_limit = match params.density_error_limit {
        Some(limit) => {
            flags |= DENSITY_GUARD;
            limit
        }
        None => 0.0,
    };
    if params.guard_action == GuardAction::Warn {
        flags |= GUARD_WARN;
    }
    // The binomial series of (1 + x)^(1/γ) − 1 where it is exact to rounding (as on the CPU).
    let series = match c.hydrostatic_series {
        Some(series) => {
            flags |= HYDROSTATIC_SERIES;
            series
        }
        None => [0.0; 4],
    };
    let mut guard_origin = [0.0f32; 3];
    let mut guard_inv_dp = 0.0;
    let mut guard_dims = [0u32; 3];
    let mut wall_words = vec![0u32];
    if params.wall_guard {
        let solids: Vec<Vector<f32, 3>> = (0..particles.len())
            // Moving solids are left out, as on the CPU: their cells move.
            .filter(|&i| {
                !particles.kinds()[i].is_fluid() && body_of.get(i).is_none_or(|&b| b == NO_BODY)
            })
            .map(|i| particles.positions()[i])
            .collect();
        if let Some(guard) = WallGuard::new(&solids, params.dp) {
            let (origin, inverse_dp, gdims, bits) = guard.raw_parts();
            flags |= WALL_GUARD;
            guard_origin = [origin.x, origin.y, origin.z];
            guard_inv_dp = inverse_dp;
            guard_dims = [gdims[0] as u32, gdims[1] as u32, gdims[2] as u32];
            wall_words = bits
                .iter()
                .flat_map(|&w| [w as u32, (w >> 32) as u32])
                .collect();
        }
    }
    let up = c.up;
    Ok((
        Params {
            n,
            dims,
            cells: cells as u32,
            scan_len: scan_len as u32,
            scan_blocks: scan_blocks as u32,
            flags,
            domain_lo: [lo.x, lo.y, lo.z],
            diffusion_mode,
            domain_hi: [hi.x, hi.y, hi.z],
            support,
            gravity: [params.gravity.x, params.gravity.y, params.gravity.z],
            h,
            up: [up.x, up.y, up.z],
            eta2: c.eta2,
            series,
            guard_origin,
            guard_inv_dp,
            guard_dims,
            tait_int: c.tait_power.integer().unwrap_or(0),
            rho0: c.rho0,
            gamma: c.gamma,
            sound_exponent: c.sound_power.exponent(),
            sound_int: c.sound_power.integer().unwrap_or(0),
            c0: c.c0,
            tait_b: c.tait_b,
            viscosity,
            diffusion_coefficient: c.diffusion.map_or(0.0, |d| d.coefficient),
            hydrostatic_gz: c.hydrostatic_gz,
            cfl: params.cfl,
            dt_min: params.dt_min,
            // DBC's floor (`SolidDensity::Continuity { min: ρ0 }`); mDBC's pass keeps its own.
            rho_min: match SphBoundary::<f32, 3>::solid_density(&DynamicBoundary, params.rho0) {
                SolidDensity::Continuity { min } => min,
                SolidDensity::Imposed => params.rho0,
            },
            density_limit,
            kernel_alpha: kernel.alpha,
            inv_h: (1.0 / h as f64) as f32,
            inv_gamma: 1.0 / params.gamma,
            reach,
            inv_cell: 1.0 / cell,
            pad: [0; 2],
            bodies: [[0.0; 4]; 2 * MAX_BODIES],
        },
        wall_words,
    ))
}

fn check_limits(context: &GpuContext, u: &Params, wall_words: usize) -> Result<(), GpuError> {
    let l = &context.limits;
    let too_large = |what, needed: u64, limit: u64| {
        if needed > limit {
            Err(GpuError::TooLarge {
                what,
                needed,
                limit,
            })
        } else {
            Ok(())
        }
    };
    too_large(
        "storage buffers per shader stage",
        STORAGE_BUFFERS as u64 + 1,
        l.max_storage_buffers_per_shader_stage as u64,
    )?;
    too_large("bind groups", 2, l.max_bind_groups as u64)?;
    too_large(
        "invocations per workgroup",
        WORKGROUP as u64,
        l.max_compute_invocations_per_workgroup as u64,
    )?;
    too_large(
        "workgroup size",
        WORKGROUP as u64,
        l.max_compute_workgroup_size_x as u64,
    )?;
    too_large(
        "workgroups per dispatch (particles / 256)",
        u.n.div_ceil(WORKGROUP).max(u.scan_blocks) as u64,
        l.max_compute_workgroups_per_dimension as u64,
    )?;
    let largest = (80 * u.n as u64)
        .max(4 * u.scan_len as u64)
        .max(4 * wall_words as u64);
    too_large(
        "storage buffer binding size (bytes; 80 per particle)",
        largest,
        l.max_storage_buffer_binding_size,
    )?;
    too_large(
        "buffer size (bytes; 80 per particle)",
        largest,
        l.max_buffer_size,
    )?;
    Ok(())
}

/// The compute pipeline of `entry` in `module`, with its override constants.
fn compute_pipeline(
    device: &wgpu::Device,
    layout: &wgpu::PipelineLayout,
    module: &wgpu::ShaderModule,
    entry: &str,
    constants: &[(&str, f64)],
) -> wgpu::ComputePipeline {
    device.create_compute_pipeline(&wgpu::ComputePipelineDescriptor {
        label: Some(entry),
        layout: Some(layout),
        module,
        entry_point: Some(entry),
        compilation_options: wgpu::PipelineCompilationOptions {
            constants,
            ..Default::default()
        },
        cache: None,
    })
}

fn wall_buffer(device: &wgpu::Device, words: &[u32]) -> wgpu::Buffer {
    device.create_buffer_init(&wgpu::util::BufferInitDescriptor {
        label: Some("wall_bits"),
        contents: bytemuck::cast_slice(words),
        usage: wgpu::BufferUsages::STORAGE,
    })
}

fn ghost_buffer(device: &wgpu::Device, entries: &[[f32; 4]]) -> wgpu::Buffer {
    device.create_buffer_init(&wgpu::util::BufferInitDescriptor {
        label: Some("ghost"),
        contents: bytemuck::cast_slice(entries),
        usage: wgpu::BufferUsages::STORAGE | wgpu::BufferUsages::COPY_DST,
    })
}

fn bind_group(
    device: &wgpu::Device,
    layout: &wgpu::BindGroupLayout,
    b: &Buffers,
) -> wgpu::BindGroup {
    let buffers = [
        &b.params,
        &b.status,
        &b.position_density,
        &b.velocity_mass,
        &b.info,
        &b.step_start,
        &b.rates,
        &b.pair_side,
        &b.cell_rank,
        &b.cell_start,
        &b.block_sums,
        &b.scratch,
        &b.wall_bits,
        &b.ghost,
    ];
    let entries: Vec<wgpu::BindGroupEntry> = buffers
        .iter()
        .enumerate()
        .map(|(binding, buffer)| wgpu::BindGroupEntry {
            binding: binding as u32,
            resource: buffer.as_entire_binding(),
        })
        .collect();
    device.create_bind_group(&wgpu::BindGroupDescriptor {
        label: Some("meshfree sph"),
        layout,
        entries: &entries,
    })
}

fn storage_entry(binding: u32, read_only: bool) -> wgpu::BindGroupLayoutEntry {
    wgpu::BindGroupLayoutEntry {
        binding,
        visibility: wgpu::ShaderStages::COMPUTE,
        ty: wgpu::BindingType::Buffer {
            ty: wgpu::BufferBindingType::Storage { read_only },
            has_dynamic_offset: false,
            min_binding_size: None,
        },
        count: None,
    }
}

fn bind_group_layout(device: &wgpu::Device) -> wgpu::BindGroupLayout {
    let mut entries = vec![wgpu::BindGroupLayoutEntry {
        binding: 0,
        visibility: wgpu::ShaderStages::COMPUTE,
        ty: wgpu::BindingType::Buffer {
            ty: wgpu::BufferBindingType::Uniform,
            has_dynamic_offset: false,
            min_binding_size: None,
        },
        count: None,
    }];
    entries.extend((1..=11).map(|b| storage_entry(b, false)));
    entries.push(storage_entry(12, true));
    entries.push(storage_entry(13, true));
    device.create_bind_group_layout(&wgpu::BindGroupLayoutDescriptor {
        label: Some("meshfree sph"),
        entries: &entries,
    })
}
