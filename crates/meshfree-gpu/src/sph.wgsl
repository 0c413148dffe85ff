// Weakly-compressible SPH on the GPU, in f32: the same physics as meshfree-sph's CPU solver
// (momentum Eq. (3) with Π_ab of Eq. (4) or laminar viscosity, continuity with the density
// diffusion of Eq. (6), the Wendland kernel of Eq. (5), the Tait equation Eq. (7), dynamic
// boundaries, symplectic integration and the variable time step). Equation numbers are those of
// the reference paper.
//
// One step is a fixed sequence of dispatches that the host records once per batch:
//   begin_step, [assign_cells, scan_reduce, scan_blocks, scan_apply, scatter, copies,
//   interact] (predictor stage), time_step, predictor, [the same stage] (corrector), corrector,
//   locate_density, end_step.
// Whether a step runs is decided on the GPU (simulated time below the batch's target, no
// error), so a batch of steps needs no read-back until it ends.

struct Params {
    n: u32,
    dims_x: u32,
    dims_y: u32,
    dims_z: u32,
    cells: u32,
    scan_len: u32,
    scan_blocks: u32,
    flags: u32,
    domain_lo: vec3<f32>,
    diffusion_mode: u32,
    domain_hi: vec3<f32>,
    support: f32,
    gravity: vec3<f32>,
    h: f32,
    up: vec3<f32>,
    eta2: f32,
    series: vec4<f32>,
    guard_origin: vec3<f32>,
    guard_inv_dp: f32,
    guard_dims: vec3<u32>,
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
    // Cells per support radius: the stencil reaches this many cells each way.
    reach: u32,
    // 1 / cell size.
    inv_cell: f32,
    // Slope η of the Riemann dissipation between fluid particles; 0: none.
    riemann_eta: f32,
    // ∇·r below which a fluid particle is at the free surface and carries no tension
    // (meshfree_sph's FreeSurfacePressure::NonNegative); 0: the equation of state everywhere.
    free_surface_threshold: f32,
    // Imposed linear motions of solids: [2k] velocity and start, [2k + 1].x stop.
    bodies: array<vec4<f32>, 16>,
}

const NO_BODY: u32 = 0xffffffffu;

// Flags.
const LAMINAR: u32 = 1u;
const REMOVE_ESCAPED: u32 = 2u;
const DENSITY_GUARD: u32 = 4u;
const WALL_GUARD: u32 = 8u;
const GUARD_WARN: u32 = 16u;
const HYDROSTATIC_SERIES: u32 = 32u;
// Modified dynamic boundaries: boundary densities from ghost nodes (the `mdbc` kernel), not
// integrated.
const MDBC: u32 = 64u;
// mDBC wall tension (meshfree-boundary's `Tension`): only boundary particles whose ghost node
// is resolved (a regular first-order correction) and whose water does not run into the wall
// may pull the fluid, or none. Neither flag: every pair keeps its pressure sum.
const MDBC_TENSION_RESOLVED: u32 = 128u;
const MDBC_TENSION_NOWHERE: u32 = 256u;
// The Riemann dissipation at mDBC walls too, along the wall's normal (the ghost offset's
// direction): meshfree_sph's PressureDissipation with `walls`.
const RIEMANN_WALLS: u32 = 512u;
// Added to a boundary particle's kind in `pair_side.w` when it may not pull (u32() truncates
// it away wherever the kind is read).
const NO_PULL: f32 = 0.5;

// Diffusion modes.
const DIFFUSION_NONE: u32 = 0u;
const DIFFUSION_MOLTENI: u32 = 1u;
const DIFFUSION_FOURTAKAS: u32 = 2u;
const DIFFUSION_FOURTAKAS_FULL: u32 = 3u;

// Particle kinds (info.y).
const FLUID: u32 = 0u;
const BOUNDARY: u32 = 1u;
const DEAD: u32 = 2u;

// Error codes.
const E_NON_FINITE: u32 = 1u;
const E_ESCAPED: u32 = 2u;
const E_TIME_STEP: u32 = 3u;
const E_DENSITY: u32 = 4u;
const E_WALL: u32 = 5u;

// Quantities of E_NON_FINITE.
const Q_POSITION: u32 = 0u;
const Q_VELOCITY: u32 = 1u;
const Q_DENSITY: u32 = 2u;

// Slots of the status buffer (mirrored in status.rs).
const S_ACTIVE: u32 = 0u;
const S_ERROR: u32 = 1u;
const S_ERR_PARTICLE: u32 = 2u;
const S_ERR_QUANTITY: u32 = 3u;
const S_ERR_VALUE: u32 = 4u;
const S_ERR_X: u32 = 5u;
const S_ERR_COUNT: u32 = 8u;
const S_ACC2: u32 = 9u;
const S_VISC: u32 = 10u;
const S_SOUND: u32 = 11u;
const S_DENSITY_ERR: u32 = 12u;
const S_DENSITY_AT: u32 = 13u;
const S_WALL_AT: u32 = 14u;
const S_DT: u32 = 15u;
const S_TIME_HI: u32 = 16u;
const S_TIME_LO: u32 = 17u;
const S_STEPS: u32 = 18u;
const S_TARGET_HI: u32 = 19u;
const S_TARGET_LO: u32 = 20u;
// No step passes this time (two floats; f32::MAX when unset): the step that would is shortened.
const S_END_HI: u32 = 36u;
const S_END_LO: u32 = 37u;
// 1 while the step is a shortened last one: it ends exactly on the end time.
const S_LANDING: u32 = 38u;
const S_BUDGET: u32 = 21u;
const S_ESCAPED: u32 = 22u;
const S_BATCH_STEPS: u32 = 23u;
const S_WARN_COUNT: u32 = 24u;
const S_WARN_CODE: u32 = 25u;
const S_WARN_PARTICLE: u32 = 26u;
const S_WARN_STEP: u32 = 27u;
const S_WARN_VALUE: u32 = 28u;
const S_WARN_TIME: u32 = 29u;
const S_WARN_X: u32 = 30u;
const S_ERR_STEP: u32 = 33u;
const S_ERR_TIME: u32 = 34u;
const S_FLUID_ALIVE: u32 = 35u;

const NONE: u32 = 0xffffffffu;
const WG: u32 = 256u;
// Counts scanned per workgroup (WG threads × 4).
const CHUNK: u32 = 1024u;

// The predictor's interaction also reduces the time-step criteria.
override PREDICTOR: bool = true;

@group(0) @binding(0) var<uniform> params: Params;
@group(0) @binding(1) var<storage, read_write> status: array<atomic<u32>>;
// xyz: position, w: density.
@group(0) @binding(2) var<storage, read_write> position_density: array<vec4<f32>>;
// xyz: velocity, w: mass.
@group(0) @binding(3) var<storage, read_write> velocity_mass: array<vec4<f32>>;
// x: index in the host's particle set, y: kind, z: body of an imposed motion (or NO_BODY),
// w: 1 for an mDBC boundary particle that may not pull the fluid (set by `mdbc`) or a fluid
// particle at the free surface (set by `free_surface`), else 0.
@group(0) @binding(4) var<storage, read_write> info: array<vec4<u32>>;
// Symplectic start of step: [0, n) position and density, [n, 2n) velocity and mass; for a
// solid particle that moves, [n, 2n) holds its position at t = 0 instead.
@group(0) @binding(5) var<storage, read_write> step_start: array<vec4<f32>>;
// xyz: acceleration, w: density rate.
@group(0) @binding(6) var<storage, read_write> rates: array<vec4<f32>>;
// x: pressure, y: sound speed, z: 1/ρ, w: kind.
@group(0) @binding(7) var<storage, read_write> pair_side: array<vec4<f32>>;
// x: cell, y: rank of the particle among those of its cell.
@group(0) @binding(8) var<storage, read_write> cell_rank: array<vec2<u32>>;
// Counts per cell, then (after the scan) the first sorted index of each cell.
@group(0) @binding(9) var<storage, read_write> cell_start: array<atomic<u32>>;
@group(0) @binding(10) var<storage, read_write> block_sums: array<u32>;
// Five blocks of n: the sorted copies of the four state buffers above (step_start is two).
@group(0) @binding(11) var<storage, read_write> scratch: array<vec4<u32>>;
// One bit per cell behind the first layer of a wall (meshfree_core::guard::WallGuard).
@group(0) @binding(12) var<storage, read> wall_bits: array<u32>;
// mDBC: the offset from each particle (by host index, info.x) to its ghost node; w = 1 where
// there is one.
@group(0) @binding(13) var<storage, read> ghost: array<vec4<f32>>;

var<workgroup> shared_sums: array<u32, WG>;

fn load_f32(slot: u32) -> f32 {
    return bitcast<f32>(atomicLoad(&status[slot]));
}

fn store_f32(slot: u32, value: f32) {
    atomicStore(&status[slot], bitcast<u32>(value));
}

fn is_active() -> bool {
    return atomicLoad(&status[S_ACTIVE]) != 0u;
}

// Finite test on the bits: compilers may assume that floats are never NaN.
fn finite(x: f32) -> bool {
    return (bitcast<u32>(x) & 0x7f800000u) != 0x7f800000u;
}

fn finite3(x: vec3<f32>) -> bool {
    return finite(x.x) && finite(x.y) && finite(x.z);
}

fn max_into(slot: u32, value: f32) {
    // Non-negative floats order like their bits.
    if (finite(value) && value > 0.0) {
        atomicMax(&status[slot], bitcast<u32>(value));
    }
}

// Records the first error of the batch and stops it.
fn fail(code: u32, i: u32, quantity: u32, value: f32, x: vec3<f32>) {
    loop {
        let r = atomicCompareExchangeWeak(&status[S_ERROR], 0u, code);
        if (r.exchanged) {
            atomicStore(&status[S_ERR_PARTICLE], info[i].x);
            atomicStore(&status[S_ERR_QUANTITY], quantity);
            store_f32(S_ERR_VALUE, value);
            store_f32(S_ERR_X, x.x);
            store_f32(S_ERR_X + 1u, x.y);
            store_f32(S_ERR_X + 2u, x.z);
            atomicStore(&status[S_ERR_STEP], atomicLoad(&status[S_STEPS]) + 1u);
            store_f32(S_ERR_TIME, load_f32(S_TIME_HI));
            break;
        }
        if (r.old_value != 0u) {
            break;
        }
    }
    atomicStore(&status[S_ACTIVE], 0u);
}

// x^e as meshfree_sph::Power evaluates it: the same multiplications when e is an integer.
fn power(x: f32, e: f32, integer: u32) -> f32 {
    if (integer == 0u) {
        return pow(x, e);
    }
    var result = 1.0;
    var base = x;
    var k = integer;
    loop {
        if (k == 0u) {
            break;
        }
        if ((k & 1u) == 1u) {
            result = result * base;
        }
        k = k >> 1u;
        if (k > 0u) {
            base = base * base;
        }
    }
    return result;
}

fn cell_coords(x: vec3<f32>) -> vec3<u32> {
    let f = floor((x - params.domain_lo) * params.inv_cell);
    let ghosts = 2u * params.reach + 1u;
    let hi = vec3<f32>(
        f32(params.dims_x - ghosts),
        f32(params.dims_y - ghosts),
        f32(params.dims_z - ghosts)
    );
    let c = clamp(f, vec3<f32>(0.0), hi);
    return vec3<u32>(c) + vec3<u32>(params.reach);
}

fn cell_index(c: vec3<u32>) -> u32 {
    return c.x + params.dims_x * (c.y + params.dims_y * c.z);
}

// The stencil of a cell: (2k + 1)² rows of 2k + 1 cells (k = params.reach), each row one
// contiguous range of the sorted order. Rows are numbered z-major, then y.
fn stencil_rows() -> u32 {
    let width = 2u * params.reach + 1u;
    return width * width;
}

// The sorted indices [x, y) of the particles in row `row` of the stencil of `cell`.
fn stencil_row(cell: vec3<u32>, row: u32) -> vec2<u32> {
    let k = params.reach;
    let width = 2u * k + 1u;
    let first = cell_index(vec3<u32>(cell.x - k, cell.y + row % width - k, cell.z + row / width - k));
    return vec2<u32>(atomicLoad(&cell_start[first]), atomicLoad(&cell_start[first + width]));
}

fn outside_domain(x: vec3<f32>) -> bool {
    return any(x < params.domain_lo) || any(x > params.domain_hi);
}

// ---------------------------------------------------------------------------------------------
// Step control.

@compute @workgroup_size(1)
fn begin_step() {
    var running = 0u;
    if (atomicLoad(&status[S_ERROR]) == 0u) {
        // time < target, compared as the two-float sums they are.
        let behind = (load_f32(S_TIME_HI) - load_f32(S_TARGET_HI))
            + (load_f32(S_TIME_LO) - load_f32(S_TARGET_LO));
        let budget = atomicLoad(&status[S_BUDGET]);
        if (behind < 0.0 && budget > 0u) {
            running = 1u;
            atomicStore(&status[S_BUDGET], budget - 1u);
        }
    }
    atomicStore(&status[S_ACTIVE], running);
    atomicStore(&status[S_ACC2], 0u);
    atomicStore(&status[S_VISC], 0u);
    atomicStore(&status[S_SOUND], 0u);
    atomicStore(&status[S_DENSITY_ERR], 0u);
    atomicStore(&status[S_DENSITY_AT], NONE);
    atomicStore(&status[S_WALL_AT], NONE);
}

// ---------------------------------------------------------------------------------------------
// Cell list: cell index and rank (atomic histogram), exclusive scan, scatter into cell order.

@compute @workgroup_size(WG)
fn assign_cells(@builtin(global_invocation_id) gid: vec3<u32>) {
    let i = gid.x;
    if (i >= params.n || !is_active()) {
        return;
    }
    var kind = info[i].y;
    // Removed particles gather in the last bucket, after every cell.
    var cell = params.cells;
    if (kind != DEAD) {
        let x = position_density[i].xyz;
        if (!finite3(x)) {
            fail(E_NON_FINITE, i, Q_POSITION, 0.0, x);
            return;
        }
        if (outside_domain(x)) {
            if ((params.flags & REMOVE_ESCAPED) != 0u) {
                info[i].y = DEAD;
                atomicAdd(&status[S_ESCAPED], 1u);
                if (kind == FLUID) {
                    atomicSub(&status[S_FLUID_ALIVE], 1u);
                }
            } else {
                atomicAdd(&status[S_ERR_COUNT], 1u);
                fail(E_ESCAPED, i, 0u, 0.0, x);
                return;
            }
        } else {
            cell = cell_index(cell_coords(x));
        }
    }
    let rank = atomicAdd(&cell_start[cell], 1u);
    cell_rank[i] = vec2<u32>(cell, rank);
}

// Exclusive scan of shared_sums in place; returns the total.
fn scan_shared(t: u32) -> u32 {
    var offset = 1u;
    loop {
        if (offset >= WG) {
            break;
        }
        var add = 0u;
        if (t >= offset) {
            add = shared_sums[t - offset];
        }
        workgroupBarrier();
        shared_sums[t] = shared_sums[t] + add;
        workgroupBarrier();
        offset = offset << 1u;
    }
    let total = shared_sums[WG - 1u];
    workgroupBarrier();
    return total;
}

fn load_count(k: u32) -> u32 {
    if (k < params.scan_len) {
        return atomicLoad(&cell_start[k]);
    }
    return 0u;
}

@compute @workgroup_size(WG)
fn scan_reduce(@builtin(workgroup_id) wid: vec3<u32>, @builtin(local_invocation_id) lid: vec3<u32>) {
    let t = lid.x;
    let base = wid.x * CHUNK + t * 4u;
    shared_sums[t] = load_count(base) + load_count(base + 1u) + load_count(base + 2u)
        + load_count(base + 3u);
    workgroupBarrier();
    let total = scan_shared(t);
    if (t == 0u) {
        block_sums[wid.x] = total;
    }
}

@compute @workgroup_size(WG)
fn scan_blocks(@builtin(local_invocation_id) lid: vec3<u32>) {
    let t = lid.x;
    let blocks = params.scan_blocks;
    let per = (blocks + WG - 1u) / WG;
    let first = t * per;
    var sum = 0u;
    for (var k = 0u; k < per; k = k + 1u) {
        if (first + k < blocks) {
            sum = sum + block_sums[first + k];
        }
    }
    shared_sums[t] = sum;
    workgroupBarrier();
    scan_shared(t);
    // shared_sums[t] is now inclusive; the exclusive prefix of this thread's run:
    var running = shared_sums[t] - sum;
    for (var k = 0u; k < per; k = k + 1u) {
        if (first + k < blocks) {
            let v = block_sums[first + k];
            block_sums[first + k] = running;
            running = running + v;
        }
    }
}

@compute @workgroup_size(WG)
fn scan_apply(@builtin(workgroup_id) wid: vec3<u32>, @builtin(local_invocation_id) lid: vec3<u32>) {
    let t = lid.x;
    let base = wid.x * CHUNK + t * 4u;
    let c0 = load_count(base);
    let c1 = load_count(base + 1u);
    let c2 = load_count(base + 2u);
    let c3 = load_count(base + 3u);
    let sum = c0 + c1 + c2 + c3;
    shared_sums[t] = sum;
    workgroupBarrier();
    scan_shared(t);
    let first = block_sums[wid.x] + shared_sums[t] - sum;
    if (base < params.scan_len) {
        atomicStore(&cell_start[base], first);
    }
    if (base + 1u < params.scan_len) {
        atomicStore(&cell_start[base + 1u], first + c0);
    }
    if (base + 2u < params.scan_len) {
        atomicStore(&cell_start[base + 2u], first + c0 + c1);
    }
    if (base + 3u < params.scan_len) {
        atomicStore(&cell_start[base + 3u], first + c0 + c1 + c2);
    }
}

// Moves every particle to its sorted slot (into scratch; the host copies it back) and evaluates
// the equation of state, Eq. (7), and the sound speed c = c0 (ρ/ρ0)^((γ−1)/2) there. In a step
// that does not run, every particle keeps its slot.
@compute @workgroup_size(WG)
fn scatter(@builtin(global_invocation_id) gid: vec3<u32>) {
    let i = gid.x;
    let n = params.n;
    if (i >= n) {
        return;
    }
    var slot = i;
    if (is_active()) {
        let cr = cell_rank[i];
        slot = atomicLoad(&cell_start[cr.x]) + cr.y;
    }
    let xr = position_density[i];
    let kind = info[i].y;
    scratch[slot] = bitcast<vec4<u32>>(xr);
    scratch[n + slot] = bitcast<vec4<u32>>(velocity_mass[i]);
    scratch[2u * n + slot] = info[i];
    scratch[3u * n + slot] = bitcast<vec4<u32>>(step_start[i]);
    scratch[4u * n + slot] = bitcast<vec4<u32>>(step_start[n + i]);
    if (kind == DEAD) {
        pair_side[slot] = vec4<f32>(0.0, 0.0, 0.0, f32(DEAD));
        return;
    }
    let rho = xr.w;
    let ratio = rho / params.rho0;
    let pressure = params.tait_b * (power(ratio, params.gamma, params.tait_int) - 1.0);
    let sound = params.c0 * power(ratio, params.sound_exponent, params.sound_int);
    pair_side[slot] = vec4<f32>(pressure, sound, 1.0 / rho, f32(kind));
}

// ---------------------------------------------------------------------------------------------
// Interaction.

// The kernel (`kernel_value`, `gradient_factor`) is prepended by the host: `GpuKernel::wgsl`.

// mDBC (English et al. 2022), as meshfree-boundary's ModifiedDynamicBoundary: the density at
// each boundary particle's ghost node, interpolated from the fluid with the first-order
// correction (a 4×4 system; Shepard when |det| < 1e-3, ρ0 without fluid), extrapolated back
// to the particle and kept ≥ ρ0; then its pressure and sound speed (Eq. (7)). In f32 (the CPU
// model accumulates in f64). Runs after the sort, before each interaction.
@compute @workgroup_size(WG)
fn mdbc(@builtin(global_invocation_id) gid: vec3<u32>) {
    let a = gid.x;
    if (a >= params.n || !is_active() || info[a].y != BOUNDARY) {
        return;
    }
    let g = ghost[info[a].x];
    let xa = position_density[a];
    var rho = params.rho0;
    var resolved = false;
    var runs_in = false;
    if (g.w != 0.0) {
        let node = xa.xyz + g.xyz;
        var m = array<vec4<f32>, 4>(vec4<f32>(0.0), vec4<f32>(0.0), vec4<f32>(0.0), vec4<f32>(0.0));
        var rhs = vec4<f32>(0.0);
        var velocity_sum = vec3<f32>(0.0);
        let cell = cell_coords(node);
        let rows = stencil_rows();
        for (var row = 0u; row < rows; row = row + 1u) {
            let span = stencil_row(cell, row);
            for (var b = span.x; b < span.y; b = b + 1u) {
                if (u32(pair_side[b].w) != FLUID) {
                    continue;
                }
                let xb = position_density[b];
                let offset = node - xb.xyz;
                let r = sqrt(dot(offset, offset));
                if (r >= params.support) {
                    continue;
                }
                let volume = velocity_mass[b].w / xb.w;
                let f = volume * gradient_factor(r);
                let basis = vec4<f32>(volume * kernel_value(r), f * offset);
                for (var k = 0u; k < 4u; k = k + 1u) {
                    m[k] = m[k] + basis[k] * vec4<f32>(1.0, offset);
                }
                rhs = rhs + basis * xb.w;
                velocity_sum = velocity_sum + velocity_mass[b].xyz * basis.x;
            }
        }
        let sum = m[0].x;
        // Water that runs into the wall at the ghost node (its Shepard velocity relative to
        // the wall against the offset, which points into the fluid) is not held by it.
        runs_in = sum > 0.0 && dot(velocity_sum / sum - velocity_mass[a].xyz, g.xyz) < 0.0;
        // Before the elimination rewrites rhs.
        let shepard = rhs.x / sum;
        if (sum > 0.0) {
            // Gaussian elimination with partial pivoting; the unknowns are [ρ_g, −∇ρ].
            var det = 1.0;
            for (var c = 0u; c < 4u; c = c + 1u) {
                var p = c;
                for (var k = c + 1u; k < 4u; k = k + 1u) {
                    if (abs(m[k][c]) > abs(m[p][c])) {
                        p = k;
                    }
                }
                if (p != c) {
                    let t = m[p];
                    m[p] = m[c];
                    m[c] = t;
                    let tr = rhs[p];
                    rhs[p] = rhs[c];
                    rhs[c] = tr;
                    det = -det;
                }
                let pivot = m[c][c];
                det = det * pivot;
                if (pivot == 0.0) {
                    break;
                }
                for (var k = c + 1u; k < 4u; k = k + 1u) {
                    let factor = m[k][c] / pivot;
                    m[k] = m[k] - factor * m[c];
                    rhs[k] = rhs[k] - factor * rhs[c];
                }
            }
            if (abs(det) >= 1.0e-3 && finite(det)) {
                resolved = true;
                var u = vec4<f32>(0.0);
                for (var kk = 0u; kk < 4u; kk = kk + 1u) {
                    let k = 3u - kk;
                    var s = rhs[k];
                    for (var j = k + 1u; j < 4u; j = j + 1u) {
                        s = s - m[k][j] * u[j];
                    }
                    u[k] = s / m[k][k];
                }
                // ρ_i = ρ_g + ∇ρ·(x_i − x_g) = u0 + (−∇ρ)·offset.
                let extrapolated = u.x + dot(u.yzw, g.xyz);
                if (finite(extrapolated) && extrapolated > 0.0) {
                    rho = extrapolated;
                } else {
                    rho = u.x;
                }
            } else {
                rho = shepard;
            }
        }
    }
    rho = max(rho, params.rho0);
    position_density[a].w = rho;
    let ratio = rho / params.rho0;
    let pressure = params.tait_b * (power(ratio, params.gamma, params.tait_int) - 1.0);
    let sound = params.c0 * power(ratio, params.sound_exponent, params.sound_int);
    let pulls = (params.flags & MDBC_TENSION_NOWHERE) == 0u
        && ((resolved && !runs_in) || (params.flags & MDBC_TENSION_RESOLVED) == 0u);
    var kind = f32(BOUNDARY);
    if (!pulls) {
        kind = kind + NO_PULL;
    }
    pair_side[a] = vec4<f32>(pressure, sound, 1.0 / rho, kind);
    info[a].w = select(1u, 0u, pulls);
}

// ρ0 [(1 + ρ0 |g| dz / B)^(1/γ) − 1], Fourtakas' hydrostatic density difference.
fn hydrostatic_difference(dz: f32) -> f32 {
    let x = params.hydrostatic_gz * dz;
    if ((params.flags & HYDROSTATIC_SERIES) != 0u) {
        let c = params.series;
        return params.rho0 * x * (c.x + x * (c.y + x * (c.z + x * c.w)));
    }
    return params.rho0 * (pow(1.0 + x, params.inv_gamma) - 1.0);
}

// The free-surface pressure floor (meshfree_sph's FreeSurfacePressure::NonNegative, dispatched
// only when it is on): a fluid particle whose divergence of position ∇·r = −Σ_b V_b r_ab·∇W_ab
// (fluid and boundary neighbours, V_b = m_b/ρ_b) is below the threshold is at the free
// surface (Lee et al. 2008): info.w = 1, and its pressure is max(p, 0). Runs after the equation
// of state (scatter, mdbc), before each interaction; reads only the neighbours' 1/ρ and kind,
// writes only its own pressure.
@compute @workgroup_size(WG)
fn free_surface(@builtin(global_invocation_id) gid: vec3<u32>) {
    let a = gid.x;
    if (a >= params.n || !is_active() || info[a].y != FLUID) {
        return;
    }
    let xa = position_density[a].xyz;
    let cell = cell_coords(xa);
    var divergence = 0.0;
    let rows = stencil_rows();
    for (var row = 0u; row < rows; row = row + 1u) {
        let span = stencil_row(cell, row);
        for (var b = span.x; b < span.y; b = b + 1u) {
            if (b == a) {
                continue;
            }
            let offset = xa - position_density[b].xyz;
            let r = sqrt(dot(offset, offset));
            if (r >= params.support || u32(pair_side[b].w) == DEAD) {
                continue;
            }
            divergence = divergence
                - velocity_mass[b].w * pair_side[b].z * r * r * gradient_factor(r);
        }
    }
    let at_surface = divergence < params.free_surface_threshold;
    info[a].w = select(0u, 1u, at_surface);
    if (at_surface && pair_side[a].x < 0.0) {
        pair_side[a].x = 0.0;
    }
}

// Accelerations (Eq. (3) with Eq. (4) or laminar viscosity, plus gravity) of fluid particles and
// density rates (with Eq. (6) for fluid pairs) of fluid and boundary particles. A boundary
// particle sees only fluid neighbours.
@compute @workgroup_size(WG)
fn interact(@builtin(global_invocation_id) gid: vec3<u32>) {
    let a = gid.x;
    if (a >= params.n || !is_active()) {
        return;
    }
    let side_a = pair_side[a];
    let kind_a = u32(side_a.w);
    if (kind_a == DEAD) {
        rates[a] = vec4<f32>(0.0);
        return;
    }
    let xa = position_density[a];
    let va = velocity_mass[a].xyz;
    let rho_a = xa.w;
    let pa = side_a.x;
    let ca = side_a.y;
    let inv_rho_a = side_a.z;
    if (kind_a != FLUID && (params.flags & MDBC) != 0u) {
        // mDBC sets boundary densities itself: no continuity equation for them.
        rates[a] = vec4<f32>(0.0);
        if (PREDICTOR) {
            max_into(S_SOUND, ca);
        }
        return;
    }
    let cell = cell_coords(xa.xyz);
    let laminar = (params.flags & LAMINAR) != 0u;
    let mode = params.diffusion_mode;
    let hydrostatic = mode == DIFFUSION_FOURTAKAS || mode == DIFFUSION_FOURTAKAS_FULL;

    var acc = vec3<f32>(0.0);
    var drho = 0.0;
    // From boundary particles that may not pull: they compress but never stretch below ρ0.
    var push_only = 0.0;
    var diffusion = 0.0;
    var near_solid = false;
    var viscous_rate = 0.0;
    let rows = stencil_rows();
    for (var row = 0u; row < rows; row = row + 1u) {
        let span = stencil_row(cell, row);
        for (var b = span.x; b < span.y; b = b + 1u) {
            if (b == a) {
                continue;
            }
            let xb = position_density[b];
            let offset = xa.xyz - xb.xyz;
            let r = sqrt(dot(offset, offset));
            if (r >= params.support) {
                continue;
            }
            let side_b = pair_side[b];
            let kind_b = u32(side_b.w);
            if (kind_a != FLUID && kind_b != FLUID) {
                continue;
            }
            let vb = velocity_mass[b];
            let mb = vb.w;
            let grad = offset * gradient_factor(r);
            let vab = va - vb.xyz;
            if (kind_a != FLUID) {
                viscous_rate = max(viscous_rate, dot(vab, offset) / (r * r + params.eta2));
                drho = drho + mb * dot(vab, grad);
                continue;
            }
            let inv_r2_eta2 = 1.0 / (r * r + params.eta2);
            let v_dot_r = dot(vab, offset);
            viscous_rate = max(viscous_rate, v_dot_r * inv_r2_eta2);
            let rho_b = xb.w;
            var pressure_sum = pa + side_b.x;
            if (params.riemann_eta > 0.0 && kind_b == FLUID && v_dot_r < 0.0) {
                // Zhang et al.'s low-dissipation Riemann term: ρ0 min(η u, c0) u for a pair
                // approaching at u (meshfree_sph's PairConstants::riemann_pressure).
                let approach = -v_dot_r / r;
                pressure_sum = pressure_sum
                    + params.rho0 * min(params.riemann_eta * approach, params.c0) * approach;
            } else if (params.riemann_eta > 0.0 && kind_b != FLUID
                && (params.flags & (RIEMANN_WALLS | MDBC)) == (RIEMANN_WALLS | MDBC)) {
                // The wall's share along its normal n (into the fluid): the jump against the
                // fluid particle's mirror state, u = 2 (v_wall − v_a)·n (meshfree_sph's
                // PairConstants::wall_jump and wall_riemann_pressure).
                let g = ghost[info[b].x];
                if (g.w > 0.0) {
                    let jump = -2.0 * dot(vab, normalize(g.xyz));
                    if (jump > 0.0) {
                        pressure_sum = pressure_sum
                            + params.rho0 * min(params.riemann_eta * jump, params.c0) * jump;
                    }
                }
            }
            let pulls = fract(side_b.w) == 0.0;
            if (!pulls) {
                // A wall that may not pull only ever pushes the fluid particle away.
                pressure_sum = max(pressure_sum, 0.0);
            }
            var coefficient = pressure_sum * inv_rho_a * side_b.z;
            if (laminar) {
                let r_dot_grad = dot(offset, grad);
                acc = acc + vab * (mb * 4.0 * params.viscosity * r_dot_grad * inv_r2_eta2
                    / (rho_a + rho_b));
            } else if (v_dot_r < 0.0) {
                let mu = params.h * v_dot_r * inv_r2_eta2;
                coefficient = coefficient
                    - params.viscosity * (ca + side_b.y) * mu / (rho_a + rho_b);
            }
            acc = acc - grad * (mb * coefficient);
            if (pulls) {
                drho = drho + mb * dot(vab, grad);
            } else {
                push_only = push_only + mb * dot(vab, grad);
            }
            if (mode != DIFFUSION_NONE) {
                if (kind_b == FLUID) {
                    var difference = rho_a - rho_b;
                    if (hydrostatic) {
                        difference = difference + hydrostatic_difference(dot(offset, params.up));
                    }
                    diffusion = diffusion
                        + difference * dot(offset, grad) * mb * side_b.z * inv_r2_eta2;
                } else {
                    near_solid = true;
                }
            }
        }
    }
    if (kind_a == FLUID) {
        if (push_only > 0.0 || rho_a > params.rho0) {
            drho = drho + push_only;
        }
        let off_near_boundary = mode == DIFFUSION_MOLTENI || mode == DIFFUSION_FOURTAKAS;
        if (mode != DIFFUSION_NONE && !(near_solid && off_near_boundary)) {
            drho = drho + params.diffusion_coefficient * diffusion;
        }
        acc = acc + params.gravity;
    }
    rates[a] = vec4<f32>(acc, drho);
    if (PREDICTOR) {
        if (kind_a == FLUID) {
            max_into(S_ACC2, dot(acc, acc));
        }
        max_into(S_VISC, viscous_rate);
        max_into(S_SOUND, ca);
    }
}

// Δt = CFL · min(√(h/|a|max), h / (c_max + h · max v_ab·r_ab/(r²+η²))), and 0.125 h²/ν under
// laminar viscosity (DualSPHysics' criteria).
@compute @workgroup_size(1)
fn time_step() {
    if (!is_active()) {
        return;
    }
    let h = params.h;
    let acc2 = load_f32(S_ACC2);
    var force = 3.0e38;
    if (acc2 > 0.0) {
        force = sqrt(h / sqrt(acc2));
    }
    let acoustic = h / (load_f32(S_SOUND) + h * load_f32(S_VISC));
    var dt = params.cfl * min(force, acoustic);
    if ((params.flags & LAMINAR) != 0u && params.viscosity > 0.0) {
        dt = min(dt, 0.125 * h * h / params.viscosity);
    }
    if (!(finite(dt) && dt >= params.dt_min)) {
        fail(E_TIME_STEP, 0u, 0u, dt, vec3<f32>(0.0));
        return;
    }
    // A shortened last step is exempt from dt_min, as on the CPU.
    let remaining = (load_f32(S_END_HI) - load_f32(S_TIME_HI))
        + (load_f32(S_END_LO) - load_f32(S_TIME_LO));
    var landing = 0u;
    if (remaining > 0.0 && dt >= remaining) {
        dt = remaining;
        landing = 1u;
    }
    atomicStore(&status[S_LANDING], landing);
    store_f32(S_DT, dt);
}

fn check_health(i: u32, x: vec3<f32>, v: vec3<f32>, rho: f32) -> bool {
    if (!finite3(x)) {
        fail(E_NON_FINITE, i, Q_POSITION, 0.0, x);
        return false;
    }
    if (!finite3(v)) {
        fail(E_NON_FINITE, i, Q_VELOCITY, 0.0, x);
        return false;
    }
    if (!finite(rho)) {
        fail(E_NON_FINITE, i, Q_DENSITY, 0.0, x);
        return false;
    }
    return true;
}

// meshfree_core::motion::LinearMotion: at `velocity` from `start` to `stop`, at rest otherwise.
fn displacement(body: u32, t: f32) -> vec3<f32> {
    let a = params.bodies[2u * body];
    let stop = params.bodies[2u * body + 1u].x;
    return a.xyz * max(min(t, stop) - a.w, 0.0);
}

fn body_velocity(body: u32, t: f32) -> vec3<f32> {
    let a = params.bodies[2u * body];
    if (t >= a.w && t < params.bodies[2u * body + 1u].x) {
        return a.xyz;
    }
    return vec3<f32>(0.0);
}

struct Kinematics {
    x: vec3<f32>,
    v: vec3<f32>,
}

// Position and velocity of solid particle i at t + elapsed: those of its imposed motion, or
// (x, v) as they are when it has none.
fn solid_kinematics(i: u32, elapsed: f32, x: vec3<f32>, v: vec3<f32>) -> Kinematics {
    let body = info[i].z;
    if (body == NO_BODY) {
        return Kinematics(x, v);
    }
    let t = load_f32(S_TIME_HI) + (load_f32(S_TIME_LO) + elapsed);
    return Kinematics(step_start[params.n + i].xyz + displacement(body, t), body_velocity(body, t));
}

// Whether the step runs and particle i takes part in it (not removed).
fn integrates(i: u32) -> bool {
    return i < params.n && is_active() && info[i].y != DEAD;
}

// Symplectic predictor to n + ½ with the rates at n.
@compute @workgroup_size(WG)
fn predictor(@builtin(global_invocation_id) gid: vec3<u32>) {
    let i = gid.x;
    let n = params.n;
    if (!integrates(i)) {
        return;
    }
    let kind = info[i].y;
    let xr = position_density[i];
    let vm = velocity_mass[i];
    step_start[i] = xr;
    if (kind == FLUID) {
        step_start[n + i] = vm;
    }
    let half = 0.5 * load_f32(S_DT);
    let r = rates[i];
    var x = xr.xyz;
    var v = vm.xyz;
    var rho = xr.w;
    if (kind == FLUID) {
        rho = rho + half * r.w;
        if (info[i].w != 0u) {
            // At the free surface: never stretched below ρ0 (FreeSurfacePressure).
            rho = max(rho, params.rho0);
        }
        x = x + v * half;
        v = v + r.xyz * half;
    } else {
        rho = max(rho + half * r.w, params.rho_min);
        let k = solid_kinematics(i, half, x, v);
        x = k.x;
        v = k.v;
    }
    if (check_health(i, x, v, rho)) {
        position_density[i] = vec4<f32>(x, rho);
        velocity_mass[i] = vec4<f32>(v, vm.w);
    }
}

// Whether x lies in a cell behind the first layer of a wall.
fn penetrated(x: vec3<f32>) -> bool {
    let f = (x - params.guard_origin) * params.guard_inv_dp;
    if (any(f < vec3<f32>(0.0))) {
        return false;
    }
    let c = vec3<u32>(f);
    if (any(c >= params.guard_dims)) {
        return false;
    }
    let k = c.x + params.guard_dims.x * (c.y + params.guard_dims.y * c.z);
    return (wall_bits[k / 32u] & (1u << (k % 32u))) != 0u;
}

// Symplectic corrector with the rates at n + ½: ρ^{n+1} = ρ^n (2 − ε)/(2 + ε), ε = −(Dρ/ρ) Δt.
@compute @workgroup_size(WG)
fn corrector(@builtin(global_invocation_id) gid: vec3<u32>) {
    let i = gid.x;
    let n = params.n;
    if (!integrates(i)) {
        return;
    }
    let kind = info[i].y;
    let dt = load_f32(S_DT);
    let half = 0.5 * dt;
    let xr = position_density[i];
    let vm = velocity_mass[i];
    let r = rates[i];
    let epsilon = -r.w / xr.w * dt;
    let updated = step_start[i].w * (2.0 - epsilon) / (2.0 + epsilon);
    var x = xr.xyz;
    var v = vm.xyz;
    var rho = updated;
    if (kind != FLUID && (params.flags & MDBC) != 0u) {
        rho = xr.w;
    }
    if (kind == FLUID) {
        if (info[i].w != 0u) {
            rho = max(rho, params.rho0);
        }
        let v0 = step_start[n + i].xyz;
        v = v0 + r.xyz * dt;
        x = step_start[i].xyz + (v0 + v) * half;
    } else {
        rho = max(rho, params.rho_min);
        let k = solid_kinematics(i, dt, x, v);
        x = k.x;
        v = k.v;
    }
    if (!check_health(i, x, v, rho)) {
        return;
    }
    position_density[i] = vec4<f32>(x, rho);
    velocity_mass[i] = vec4<f32>(v, vm.w);
    if (kind == FLUID) {
        if ((params.flags & DENSITY_GUARD) != 0u) {
            max_into(S_DENSITY_ERR, abs(rho / params.rho0 - 1.0));
        }
        if ((params.flags & WALL_GUARD) != 0u && penetrated(x)) {
            atomicMin(&status[S_WALL_AT], i);
        }
    }
}

// Finds a particle with the largest density error (the guard reports it).
@compute @workgroup_size(WG)
fn locate_density(@builtin(global_invocation_id) gid: vec3<u32>) {
    let i = gid.x;
    if (i >= params.n || !is_active() || info[i].y != FLUID) {
        return;
    }
    let worst = atomicLoad(&status[S_DENSITY_ERR]);
    let error = abs(position_density[i].w / params.rho0 - 1.0);
    if (error > params.density_limit && bitcast<u32>(error) == worst) {
        atomicMin(&status[S_DENSITY_AT], i);
    }
}

fn trip_guard(code: u32, i: u32, value: f32) {
    let x = position_density[i].xyz;
    if ((params.flags & GUARD_WARN) == 0u) {
        fail(code, i, 0u, value, x);
        return;
    }
    let k = atomicAdd(&status[S_WARN_COUNT], 1u);
    if (k == 0u) {
        atomicStore(&status[S_WARN_CODE], code);
        atomicStore(&status[S_WARN_PARTICLE], info[i].x);
        atomicStore(&status[S_WARN_STEP], atomicLoad(&status[S_STEPS]) + 1u);
        store_f32(S_WARN_VALUE, value);
        store_f32(S_WARN_TIME, load_f32(S_TIME_HI));
        store_f32(S_WARN_X, x.x);
        store_f32(S_WARN_X + 1u, x.y);
        store_f32(S_WARN_X + 2u, x.z);
    }
}

// Guards over the new state, then the clock: t += Δt, with the rounding error carried.
@compute @workgroup_size(1)
fn end_step() {
    if (!is_active()) {
        return;
    }
    let wall = atomicLoad(&status[S_WALL_AT]);
    let worst = atomicLoad(&status[S_DENSITY_AT]);
    if (wall != NONE) {
        trip_guard(E_WALL, wall, 0.0);
    } else if (worst != NONE) {
        trip_guard(E_DENSITY, worst, position_density[worst].w / params.rho0 - 1.0);
    }
    if (!is_active()) {
        return;
    }
    if (atomicLoad(&status[S_LANDING]) != 0u) {
        // The clock takes the end time itself: an f32 difference added back could fall short
        // by less than the clock resolves and leave steps too small to move it.
        store_f32(S_TIME_HI, load_f32(S_END_HI));
        store_f32(S_TIME_LO, load_f32(S_END_LO));
    } else {
        let dt = load_f32(S_DT);
        let hi = load_f32(S_TIME_HI);
        let y = dt + load_f32(S_TIME_LO);
        let t = hi + y;
        store_f32(S_TIME_LO, y - (t - hi));
        store_f32(S_TIME_HI, t);
    }
    atomicAdd(&status[S_STEPS], 1u);
    atomicAdd(&status[S_BATCH_STEPS], 1u);
}

// ---------------------------------------------------------------------------------------------
// Diagnostics: the neighbour lists of the current cell list (tests only).

// [n] counts, then max_neighbours host indices per particle.
@group(1) @binding(0) var<storage, read_write> neighbour_out: array<u32>;

override MAX_NEIGHBOURS: u32 = 256u;

@compute @workgroup_size(WG)
fn list_neighbours(@builtin(global_invocation_id) gid: vec3<u32>) {
    let a = gid.x;
    let n = params.n;
    if (a >= n) {
        return;
    }
    let xa = position_density[a];
    var count = 0u;
    if (info[a].y != DEAD) {
        let cell = cell_coords(xa.xyz);
        let rows = stencil_rows();
        for (var row = 0u; row < rows; row = row + 1u) {
            let span = stencil_row(cell, row);
            for (var b = span.x; b < span.y; b = b + 1u) {
                let offset = xa.xyz - position_density[b].xyz;
                if (b != a && sqrt(dot(offset, offset)) < params.support) {
                    if (count < MAX_NEIGHBOURS) {
                        neighbour_out[n + a * MAX_NEIGHBOURS + count] = info[b].x;
                    }
                    count = count + 1u;
                }
            }
        }
    }
    neighbour_out[a] = count;
}
