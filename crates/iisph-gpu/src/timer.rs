//! GPU timestamps around each compute or render pass (when the adapter has
//! TIMESTAMP_QUERY), summed per pass name over one step or frame: the per-pass breakdown of
//! the thesis's Figure 7.5, and of a rendered frame ([`crate::Renderer::profile`]).

use crate::{Error, GpuContext};
use std::sync::Mutex;

/// Most timed passes per step; later ones in a step go untimed.
const PAIRS: u32 = 512;

pub struct Timer {
    set: wgpu::QuerySet,
    resolve: wgpu::Buffer,
    period_ns: f64,
    labels: Mutex<Vec<&'static str>>,
}

impl Timer {
    /// A timer, or None where the adapter cannot write timestamps.
    pub fn new(ctx: &GpuContext) -> Option<Self> {
        if !ctx.timestamps {
            return None;
        }
        let set = ctx.device.create_query_set(&wgpu::QuerySetDescriptor {
            label: Some("pass timestamps"),
            ty: wgpu::QueryType::Timestamp,
            count: 2 * PAIRS,
        });
        let resolve = ctx.device.create_buffer(&wgpu::BufferDescriptor {
            label: Some("pass timestamps (resolved)"),
            size: 2 * PAIRS as u64 * 8,
            usage: wgpu::BufferUsages::QUERY_RESOLVE | wgpu::BufferUsages::COPY_SRC,
            mapped_at_creation: false,
        });
        Some(Self { set, resolve, period_ns: ctx.queue.get_timestamp_period() as f64, labels: Mutex::new(Vec::new()) })
    }

    /// The next free pair of timestamps, now labelled `name` (None once all are taken).
    fn take(&self, name: &'static str) -> Option<u32> {
        let mut labels = self.labels.lock().expect("timer labels");
        let k = labels.len() as u32;
        (k < PAIRS).then(|| {
            labels.push(name);
            k
        })
    }

    /// Timestamp writes for the next compute pass, labelled `name`.
    pub fn writes(&self, name: &'static str) -> Option<wgpu::ComputePassTimestampWrites<'_>> {
        self.take(name).map(|k| wgpu::ComputePassTimestampWrites {
            query_set: &self.set,
            beginning_of_pass_write_index: Some(2 * k),
            end_of_pass_write_index: Some(2 * k + 1),
        })
    }

    /// Timestamp writes for the next render pass, labelled `name`.
    pub fn render_writes(&self, name: &'static str) -> Option<wgpu::RenderPassTimestampWrites<'_>> {
        self.take(name).map(|k| wgpu::RenderPassTimestampWrites {
            query_set: &self.set,
            beginning_of_pass_write_index: Some(2 * k),
            end_of_pass_write_index: Some(2 * k + 1),
        })
    }

    /// Records the resolve of this step's timestamps.
    pub fn resolve(&self, encoder: &mut wgpu::CommandEncoder) {
        let k = self.labels.lock().expect("timer labels").len() as u32;
        if k > 0 {
            encoder.resolve_query_set(&self.set, 0..2 * k, &self.resolve, 0);
        }
    }

    /// Reads the step's timings back (ms per pass name, in first-use order) and starts
    /// the next step's.
    pub fn read(&self, ctx: &GpuContext) -> Result<Vec<(&'static str, f64)>, Error> {
        let labels = std::mem::take(&mut *self.labels.lock().expect("timer labels"));
        if labels.is_empty() {
            return Ok(Vec::new());
        }
        let bytes = ctx.read_buffer(&self.resolve, labels.len() as u64 * 16)?;
        let ticks: &[u64] = bytemuck::cast_slice(&bytes);
        let mut out: Vec<(&'static str, f64)> = Vec::new();
        for (k, name) in labels.iter().enumerate() {
            let ms = ticks[2 * k + 1].saturating_sub(ticks[2 * k]) as f64 * self.period_ns * 1e-6;
            match out.iter_mut().find(|(n, _)| n == name) {
                Some((_, total)) => *total += ms,
                None => out.push((name, ms)),
            }
        }
        Ok(out)
    }
}
