//! The GPU solver, split by job: [`uniforms`] (the constants the shader reads), [`resources`]
//! (pipelines, buffers, bindings), [`transfers`] (uploads, downloads), [`commands`] (batches
//! of steps), [`setup`] (motions, mDBC), [`diagnostics`], [`checkpoint`] and [`backend`]. The
//! physics is the shader's, `sph.wgsl`, with the kernel's WGSL prepended.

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

mod backend;
mod checkpoint;
mod commands;
mod diagnostics;
mod resources;
mod setup;
mod transfers;
mod uniforms;

pub use backend::GpuBackend;
use resources::*;
use uniforms::*;

const SHADER: &str = include_str!("../sph.wgsl");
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
/// The Riemann dissipation at mDBC walls, along their normals (`sph.wgsl`).
const RIEMANN_WALLS: u32 = 512;

const FLUID: u32 = 0;
const BOUNDARY: u32 = 1;
const DEAD: u32 = 2;

/// Weakly-compressible SPH on the GPU (wgpu compute shaders, f32): the physics of
/// [`meshfree_sph::SphSolver`] with the Wendland C2 kernel of Eq. (5), dynamic boundaries and
/// the symplectic integrator, i.e. momentum Eq. (3) with artificial viscosity Eq. (4) (or
/// laminar), continuity with the density diffusion of Eq. (6) (Molteni–Colagrossi, Fourtakas,
/// or none), the Tait equation Eq. (7), and the variable time step of DualSPHysics.
///
/// Every stage rebuilds the cell list on the GPU (cell index and an atomic histogram, an
/// exclusive prefix scan, a scatter that sorts the particle state by cell) and then runs the
/// interaction; a one-thread kernel reduces the time-step criteria. The state stays on the GPU:
/// [`advance_to`](Self::advance_to) and [`advance_past`](Self::advance_past) record many steps
/// into one submission, the GPU itself stops at the target time or at the first error, and only a 256-byte status comes back per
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
    /// The time no step passes ([`GpuSphSolver::set_end_time`]), as the host knows it.
    end_time: Option<f64>,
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
        params.check_kernel(kernel)?;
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
            free_surface: pipeline("free_surface", &[]),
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
            end_time: None,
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
