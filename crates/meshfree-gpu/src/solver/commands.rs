//! Recording and submitting steps: batches, the sort and the step's dispatches, the status
//! read back between batches.

use super::*;

impl GpuSphSolver {
    /// Advances until the simulated time reaches `t_end`, never past it (the step that would
    /// pass it is shortened on the device, as [`set_end_time`](Self::set_end_time) does), in
    /// batches as [`advance_past`](Self::advance_past). Returns the number of steps taken.
    pub fn advance_to(&mut self, t_end: f64) -> Result<u64, GpuError> {
        let end = self.end_time;
        self.set_end_time(Some(t_end));
        let advanced = self.advance_past(t_end);
        self.set_end_time(end);
        advanced
    }

    /// Advances until the simulated time reaches `t_end` (or the first error), recording up to
    /// 256 steps per submission and reading back only the status between submissions; the last
    /// step may pass `t_end` (it lands on the end time, if one is set). Returns the number of
    /// steps taken.
    pub fn advance_past(&mut self, t_end: f64) -> Result<u64, GpuError> {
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

    /// Makes no step pass `end` (s): the step that would is shortened on the device to land on
    /// it (to the two-float clock's rounding, ~1e-15 s). `None` lets steps run past any time.
    pub fn set_end_time(&mut self, end: Option<f64>) {
        self.end_time = end;
        let end = end.unwrap_or(f32::MAX as f64).min(f32::MAX as f64);
        let hi = end as f32;
        self.status.set(status::END_HI, hi.to_bits());
        self.status
            .set(status::END_LO, ((end - hi as f64) as f32).to_bits());
    }

    /// The time no step passes ([`set_end_time`](Self::set_end_time)).
    pub fn end_time(&self) -> Option<f64> {
        self.end_time
    }

    /// Runs at most `budget` steps, stopping on the GPU once the time reaches `target`.
    pub(super) fn run_batch(&mut self, target: f64, budget: u32) -> Result<u32, GpuError> {
        if self.uniform.flags & RIEMANN_WALLS != 0 && self.mdbc_flags == 0 {
            return Err(GpuError::Unsupported {
                feature: "the Riemann dissipation at walls without mDBC (it acts along the \
                          normals of mDBC's ghost nodes)",
                instead: "call use_mdbc before the first step, or set walls: false",
            });
        }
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

    pub(super) fn collect_warnings(&mut self) {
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

    pub(super) fn dispatch(
        pass: &mut wgpu::ComputePass<'_>,
        pipeline: &wgpu::ComputePipeline,
        groups: u32,
    ) {
        pass.set_pipeline(pipeline);
        pass.dispatch_workgroups(groups, 1, 1);
    }

    /// The cell-list build of one stage: histogram, scan, scatter into cell order, copy back.
    pub(super) fn encode_sort(&self, encoder: &mut wgpu::CommandEncoder) {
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

    pub(super) fn encode_step(&self, encoder: &mut wgpu::CommandEncoder) {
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
        let mut first: Vec<(&wgpu::ComputePipeline, u32)> = Vec::with_capacity(5);
        if mdbc {
            first.push((&p.mdbc, groups));
        }
        let free_surface = self.uniform.free_surface_threshold > 0.0;
        if free_surface {
            first.push((&p.free_surface, groups));
        }
        first.extend([
            (&p.interact_predictor, groups),
            (&p.time_step, 1),
            (&p.predictor, groups),
        ]);
        pass(encoder, &first);
        self.encode_sort(encoder);
        let mut last: Vec<(&wgpu::ComputePipeline, u32)> = Vec::with_capacity(6);
        if mdbc {
            last.push((&p.mdbc, groups));
        }
        if free_surface {
            last.push((&p.free_surface, groups));
        }
        last.extend([(&p.interact_corrector, groups), (&p.corrector, groups)]);
        if self.uniform.flags & DENSITY_GUARD != 0 {
            last.push((&p.locate_density, groups));
        }
        last.push((&p.end_step, 1));
        pass(encoder, &last);
    }
}
