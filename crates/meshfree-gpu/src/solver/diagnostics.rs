//! Diagnostics: the GPU's own neighbour lists, for tests against the CPU cell list.

use super::*;

impl GpuSphSolver {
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
