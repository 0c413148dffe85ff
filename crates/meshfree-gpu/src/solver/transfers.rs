//! Uploads and downloads between the host copy and the device.

use super::*;

impl GpuSphSolver {
    /// The ghost offsets in host order (the GPU's `info.x`), `w = 1` where there is one.
    pub(super) fn ghost_entries(&self) -> Vec<[f32; 4]> {
        let h = &self.host;
        (0..h.len())
            .map(|i| match self.ghost_by_id.get(h.ids()[i] as usize) {
                Some(Some(o)) if !h.kinds()[i].is_fluid() => [o.x, o.y, o.z, 1.0],
                _ => [0.0; 4],
            })
            .collect()
    }

    /// Writes the uniform block and the host copy of the state (in host order) to the GPU.
    pub(super) fn upload_state(&self) {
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

    /// Maps the first `size` bytes of a `MAP_READ` buffer once the queue is done and hands them
    /// to `read`.
    pub(super) fn map_read<R>(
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
    pub(super) fn staging_buffer(&self, size: u64) -> wgpu::Buffer {
        self.context.device.create_buffer(&wgpu::BufferDescriptor {
            label: Some("download"),
            size,
            usage: wgpu::BufferUsages::MAP_READ | wgpu::BufferUsages::COPY_DST,
            mapped_at_creation: false,
        })
    }

    /// Copies `sources` (whole buffers, in order) into `staging` and hands their bytes to
    /// `read`, one slice per source.
    pub(super) fn download<R>(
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
    pub(super) fn sync_host(&mut self) -> Result<Vec<u32>, GpuError> {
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
}
