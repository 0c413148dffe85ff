//! The GPU resources: pipelines, buffers, the bind group and its layout.

use super::*;

pub(super) struct Pipelines {
    pub(super) begin_step: wgpu::ComputePipeline,
    pub(super) assign_cells: wgpu::ComputePipeline,
    pub(super) scan_reduce: wgpu::ComputePipeline,
    pub(super) scan_blocks: wgpu::ComputePipeline,
    pub(super) scan_apply: wgpu::ComputePipeline,
    pub(super) scatter: wgpu::ComputePipeline,
    pub(super) interact_predictor: wgpu::ComputePipeline,
    pub(super) interact_corrector: wgpu::ComputePipeline,
    pub(super) time_step: wgpu::ComputePipeline,
    pub(super) predictor: wgpu::ComputePipeline,
    pub(super) corrector: wgpu::ComputePipeline,
    pub(super) locate_density: wgpu::ComputePipeline,
    pub(super) end_step: wgpu::ComputePipeline,
    pub(super) mdbc: wgpu::ComputePipeline,
    pub(super) free_surface: wgpu::ComputePipeline,
}

pub(super) struct Buffers {
    pub(super) params: wgpu::Buffer,
    pub(super) rates: wgpu::Buffer,
    pub(super) pair_side: wgpu::Buffer,
    pub(super) cell_rank: wgpu::Buffer,
    pub(super) block_sums: wgpu::Buffer,
    pub(super) wall_bits: wgpu::Buffer,
    /// mDBC ghost offsets by host index (16 bytes under DBC).
    pub(super) ghost: wgpu::Buffer,
    pub(super) status: wgpu::Buffer,
    pub(super) position_density: wgpu::Buffer,
    pub(super) velocity_mass: wgpu::Buffer,
    pub(super) info: wgpu::Buffer,
    pub(super) step_start: wgpu::Buffer,
    pub(super) cell_start: wgpu::Buffer,
    pub(super) scratch: wgpu::Buffer,
    pub(super) status_readback: wgpu::Buffer,
}

/// The compute pipeline of `entry` in `module`, with its override constants.
pub(super) fn compute_pipeline(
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

pub(super) fn wall_buffer(device: &wgpu::Device, words: &[u32]) -> wgpu::Buffer {
    device.create_buffer_init(&wgpu::util::BufferInitDescriptor {
        label: Some("wall_bits"),
        contents: bytemuck::cast_slice(words),
        usage: wgpu::BufferUsages::STORAGE,
    })
}

pub(super) fn ghost_buffer(device: &wgpu::Device, entries: &[[f32; 4]]) -> wgpu::Buffer {
    device.create_buffer_init(&wgpu::util::BufferInitDescriptor {
        label: Some("ghost"),
        contents: bytemuck::cast_slice(entries),
        usage: wgpu::BufferUsages::STORAGE | wgpu::BufferUsages::COPY_DST,
    })
}

pub(super) fn bind_group(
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

pub(super) fn storage_entry(binding: u32, read_only: bool) -> wgpu::BindGroupLayoutEntry {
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

pub(super) fn bind_group_layout(device: &wgpu::Device) -> wgpu::BindGroupLayout {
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
