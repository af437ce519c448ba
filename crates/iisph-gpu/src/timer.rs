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
    /// Fragment-shader invocations of each render pass, where the device counts them
    /// (PIPELINE_STATISTICS_QUERY: lavapipe, NVIDIA): the hardware-independent part of
    /// a frame's cost. A set and its resolve buffer.
    fragments: Option<(wgpu::QuerySet, wgpu::Buffer)>,
    /// The last read's span, ms: from its first pass's start to its last pass's end (the
    /// passes and whatever the GPU did or waited for between them).
    span_ms: Mutex<Option<f64>>,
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
        let fragments = ctx.device.features().contains(wgpu::Features::PIPELINE_STATISTICS_QUERY).then(|| {
            let set = ctx.device.create_query_set(&wgpu::QuerySetDescriptor {
                label: Some("pass fragment counts"),
                ty: wgpu::QueryType::PipelineStatistics(wgpu::PipelineStatisticsTypes::FRAGMENT_SHADER_INVOCATIONS),
                count: PAIRS,
            });
            let resolve = ctx.device.create_buffer(&wgpu::BufferDescriptor {
                label: Some("pass fragment counts (resolved)"),
                size: PAIRS as u64 * 8,
                usage: wgpu::BufferUsages::QUERY_RESOLVE | wgpu::BufferUsages::COPY_SRC,
                mapped_at_creation: false,
            });
            (set, resolve)
        });
        let period_ns = ctx.queue.get_timestamp_period() as f64;
        Some(Self { set, resolve, period_ns, labels: Mutex::new(Vec::new()), fragments, span_ms: Mutex::new(None) })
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

    /// Timestamp writes for the next render pass, labelled `name`, and where its fragment
    /// count goes (the pass begins and ends that query around its draws).
    pub fn render_writes(&self, name: &'static str) -> (Option<wgpu::RenderPassTimestampWrites<'_>>, Option<(&wgpu::QuerySet, u32)>) {
        let Some(k) = self.take(name) else { return (None, None) };
        let writes = wgpu::RenderPassTimestampWrites {
            query_set: &self.set,
            beginning_of_pass_write_index: Some(2 * k),
            end_of_pass_write_index: Some(2 * k + 1),
        };
        (Some(writes), self.fragments.as_ref().map(|(set, _)| (set, k)))
    }

    /// As [`Timer::render_writes`], for a compute pass within a rendered frame (its count,
    /// 0 fragments, keeps every query of the frame written).
    pub fn counted_writes(&self, name: &'static str) -> (Option<wgpu::ComputePassTimestampWrites<'_>>, Option<(&wgpu::QuerySet, u32)>) {
        let Some(k) = self.take(name) else { return (None, None) };
        let writes = wgpu::ComputePassTimestampWrites {
            query_set: &self.set,
            beginning_of_pass_write_index: Some(2 * k),
            end_of_pass_write_index: Some(2 * k + 1),
        };
        (Some(writes), self.fragments.as_ref().map(|(set, _)| (set, k)))
    }

    /// Records the resolve of this step's timestamps.
    pub fn resolve(&self, encoder: &mut wgpu::CommandEncoder) {
        let k = self.labels.lock().expect("timer labels").len() as u32;
        if k > 0 {
            encoder.resolve_query_set(&self.set, 0..2 * k, &self.resolve, 0);
            if let Some((set, resolve)) = &self.fragments {
                encoder.resolve_query_set(set, 0..k, resolve, 0);
            }
        }
    }

    /// The last read's span, ms: its first pass's start to its last pass's end.
    pub fn span_ms(&self) -> Option<f64> {
        *self.span_ms.lock().expect("timer span")
    }

    /// Reads the step's timings back (ms per pass name, in first-use order) and starts
    /// the next step's.
    pub fn read(&self, ctx: &GpuContext) -> Result<Vec<(&'static str, f64)>, Error> {
        Ok(self.read_counted(ctx, false)?.into_iter().map(|(name, ms, _)| (name, ms)).collect())
    }

    /// As [`Timer::read`], with each name's fragment-shader invocations (summed as the
    /// times are) where `fragments` asks for them and the device counts them (else 0):
    /// only for frames whose every pass counted (render passes, and compute passes begun
    /// with [`Timer::counted_writes`]).
    pub fn read_counted(&self, ctx: &GpuContext, fragments: bool) -> Result<Vec<(&'static str, f64, u64)>, Error> {
        let labels = std::mem::take(&mut *self.labels.lock().expect("timer labels"));
        if labels.is_empty() {
            return Ok(Vec::new());
        }
        let bytes = ctx.read_buffer(&self.resolve, labels.len() as u64 * 16)?;
        let ticks: &[u64] = bytemuck::cast_slice(&bytes);
        let counts = match (&self.fragments, fragments) {
            (Some((_, resolve)), true) => bytemuck::cast_slice(&ctx.read_buffer(resolve, labels.len() as u64 * 8)?).to_vec(),
            _ => vec![0u64; labels.len()],
        };
        let first = ticks.iter().step_by(2).min().copied().unwrap_or(0);
        let last = ticks.iter().skip(1).step_by(2).max().copied().unwrap_or(0);
        *self.span_ms.lock().expect("timer span") = Some(last.saturating_sub(first) as f64 * self.period_ns * 1e-6);
        let mut out: Vec<(&'static str, f64, u64)> = Vec::new();
        for (k, name) in labels.iter().enumerate() {
            let ms = ticks[2 * k + 1].saturating_sub(ticks[2 * k]) as f64 * self.period_ns * 1e-6;
            match out.iter_mut().find(|(n, ..)| n == name) {
                Some((_, total, count)) => {
                    *total += ms;
                    *count += counts[k];
                }
                None => out.push((name, ms, counts[k])),
            }
        }
        Ok(out)
    }
}
