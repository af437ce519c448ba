//! GPU radix sort of (key, value) pairs and cell start/end ranges.
//!
//! `RadixSort` is an LSD radix sort with 8-bit digits: per pass a per-block digit
//! histogram (`histogram`), an exclusive scan of the counts in digit-major order
//! (`scan_blocks` / `add_sums`, recursively), and a stable scatter (`scatter`). Four
//! passes sort full 32-bit keys, so the result equals a stable sort by key: with the
//! particle index as value, the same order as iisph-core's sort of `key << 32 | index`.
//! Dispatches larger than the device's per-axis workgroup limit are laid out in 2D. Every
//! entry point is a row of the pipeline table (`crate::passes::PIPELINES`), and every
//! buffer bound to it is checked against its slot's size.

use crate::layout::{RangeParams, ScanParams, SortParams, RADIX_BITS, SORT_BLOCK as BLOCK, WORKGROUP_SIZE};
use crate::pass::Pipeline;
use crate::passes::pipeline;
use crate::{Error, GpuContext, Timer};
use bytemuck::Pod;
use wgpu::util::DeviceExt;

/// Radix passes over a 32-bit key.
const PASSES: u32 = 32 / RADIX_BITS;

/// A storage buffer of `words` u32 (at least one).
fn storage(ctx: &GpuContext, label: &str, words: u64) -> wgpu::Buffer {
    ctx.device.create_buffer(&wgpu::BufferDescriptor {
        label: Some(label),
        size: words.max(1) * 4,
        usage: wgpu::BufferUsages::STORAGE | wgpu::BufferUsages::COPY_SRC | wgpu::BufferUsages::COPY_DST,
        mapped_at_creation: false,
    })
}

/// The lengths of the block-sum arrays of the recursive scan of `len` words: one word per
/// block of the level below, down to a single block.
fn scan_sums(mut len: u32) -> Vec<u32> {
    let mut sums = Vec::new();
    loop {
        let blocks = len.div_ceil(BLOCK).max(1);
        sums.push(blocks);
        if blocks <= 1 {
            return sums;
        }
        len = blocks;
    }
}

/// Workgroups (x, y) for `blocks` workgroups under a per-axis limit.
fn grid_2d(blocks: u32, max_x: u32) -> (u32, u32) {
    let x = blocks.clamp(1, max_x);
    (x, blocks.div_ceil(x).max(1))
}

fn uniform<T: Pod>(ctx: &GpuContext, label: &str, value: &T) -> wgpu::Buffer {
    ctx.device.create_buffer_init(&wgpu::util::BufferInitDescriptor {
        label: Some(label),
        contents: bytemuck::bytes_of(value),
        usage: wgpu::BufferUsages::UNIFORM,
    })
}

/// One level of the recursive exclusive scan.
struct ScanLevel {
    groups: (u32, u32),
    scan: wgpu::BindGroup,
    add: wgpu::BindGroup,
}

/// A sorter for `n` pairs held in its own buffers.
pub struct RadixSort {
    n: u32,
    groups: (u32, u32),
    pub keys: wgpu::Buffer,
    pub values: wgpu::Buffer,
    /// Ping-pong buffers (an even number of passes leaves the result in `keys`/`values`)
    /// and the digit counts: the sorter's own (`new`) or lent (`with_buffers`).
    scratch: SortScratch,
    owns_scratch: bool,
    /// The scan's block sums, always its own.
    sums: Vec<wgpu::Buffer>,
    histogram: Pipeline,
    scatter: Pipeline,
    scan_blocks: Pipeline,
    add_sums: Pipeline,
    /// Per pass: the bind groups of the scatter and of the histogram.
    passes: Vec<wgpu::BindGroup>,
    levels: Vec<ScanLevel>,
    _uniforms: Vec<wgpu::Buffer>,
}

/// The sort's scratch: ping-pong copies of the keys and values (`n` words each) and the
/// digit counts ([`SortScratch::counts_words`]).
pub struct SortScratch {
    pub keys: wgpu::Buffer,
    pub values: wgpu::Buffer,
    pub counts: wgpu::Buffer,
}

impl SortScratch {
    /// Words of the digit counts for `n` pairs: one per digit per block.
    pub fn counts_words(n: u32) -> u64 {
        crate::layout::sort_counts_words(n)
    }
}

impl RadixSort {
    /// A sorter for `n` pairs. `max_groups_x` is the per-axis dispatch limit to lay the
    /// dispatches out under (the device's, or smaller to exercise the 2D layout in tests).
    pub fn new(ctx: &GpuContext, n: u32, max_groups_x: u32) -> Result<Self, Error> {
        let n = n.max(1);
        let bytes = n as u64 * 4;
        if bytes > ctx.limits.max_storage_buffer_binding_size {
            return Err(Error::ResourceLimit(format!(
                "sorting {n} keys needs {bytes} bytes per buffer, more than the adapter's {} byte storage binding limit",
                ctx.limits.max_storage_buffer_binding_size
            )));
        }
        let keys = storage(ctx, "sort keys", n as u64);
        let values = storage(ctx, "sort values", n as u64);
        let scratch = SortScratch {
            keys: storage(ctx, "sort keys (ping-pong)", n as u64),
            values: storage(ctx, "sort values (ping-pong)", n as u64),
            counts: storage(ctx, "sort digit counts", SortScratch::counts_words(n)),
        };
        let mut sorter = Self::with_buffers(ctx, keys, values, scratch, n, max_groups_x);
        sorter.owns_scratch = true;
        Ok(sorter)
    }

    /// Bytes of a standalone sorter's own buffers for `n` pairs (the scratch and the scan
    /// sums), as [`RadixSort::new`] allocates them.
    pub fn scratch_bytes(n: u32) -> u64 {
        let n = n.max(1) as u64;
        4 * (2 * n + SortScratch::counts_words(n as u32)) + Self::scan_bytes(n as u32)
    }

    /// Bytes of the scan's block sums for `n` pairs: all a sorter on a caller's scratch
    /// allocates (besides four 16-byte uniforms per radix pass and scan level).
    pub fn scan_bytes(n: u32) -> u64 {
        4 * scan_sums(SortScratch::counts_words(n) as u32).iter().map(|&s| s as u64).sum::<u64>()
    }

    /// A sorter of the `n` pairs in `keys` and `values`, with `scratch`: buffers of at least
    /// `n` words (the counts: [`SortScratch::counts_words`]) with STORAGE, COPY_SRC and
    /// COPY_DST usage, for a caller that owns them (the simulation lends arrays that are
    /// dead while the sort runs).
    pub fn with_buffers(
        ctx: &GpuContext,
        keys: wgpu::Buffer,
        values: wgpu::Buffer,
        scratch: SortScratch,
        n: u32,
        max_groups_x: u32,
    ) -> Self {
        let max_x = max_groups_x.min(ctx.limits.max_compute_workgroups_per_dimension).max(1);
        let n = n.max(1);
        let blocks = n.div_ceil(BLOCK);
        let groups = grid_2d(blocks, max_x);
        let (keys_tmp, values_tmp) = (&scratch.keys, &scratch.values);
        let counts_len = SortScratch::counts_words(n);
        let counts = scratch.counts.clone();

        let histogram = Pipeline::new(ctx, pipeline("histogram"));
        let scatter = Pipeline::new(ctx, pipeline("scatter"));
        let scan_blocks = Pipeline::new(ctx, pipeline("scan_blocks"));
        let add_sums = Pipeline::new(ctx, pipeline("add_sums"));

        let mut buffers = Vec::new();
        let mut passes = Vec::new();
        for pass in 0..PASSES {
            let params = uniform(ctx, "sort params", &SortParams { n, shift: RADIX_BITS * pass, num_blocks: blocks, groups_x: groups.0 });
            let (src_k, src_v, dst_k, dst_v) =
                if pass % 2 == 0 { (&keys, &values, keys_tmp, values_tmp) } else { (keys_tmp, values_tmp, &keys, &values) };
            let bound = [&params, src_k, src_v, dst_k, dst_v, &counts];
            let elements = [1, n as u64, n as u64, n as u64, n as u64, counts_len];
            passes.push(scatter.bind(ctx, &bound, &elements));
            passes.push(histogram.bind(ctx, &bound, &elements));
            buffers.push(params);
        }

        // The scan levels: counts, then the block sums of each level.
        let mut levels = Vec::new();
        let mut sums_held = Vec::new();
        let mut len = counts_len as u32;
        let mut data = counts;
        for level_blocks in scan_sums(len) {
            let g = grid_2d(level_blocks, max_x);
            let sums = storage(ctx, "scan sums", level_blocks as u64);
            let params = uniform(ctx, "scan params", &ScanParams { len, groups_x: g.0 });
            let elements = [1, len as u64, level_blocks as u64];
            levels.push(ScanLevel {
                groups: g,
                scan: scan_blocks.bind(ctx, &[&params, &data, &sums], &elements),
                add: add_sums.bind(ctx, &[&params, &data, &sums], &elements),
            });
            buffers.push(params);
            sums_held.push(sums.clone());
            len = level_blocks;
            data = sums;
        }
        Self {
            n,
            groups,
            keys,
            values,
            scratch,
            owns_scratch: false,
            sums: sums_held,
            histogram,
            scatter,
            scan_blocks,
            add_sums,
            passes,
            levels,
            _uniforms: buffers,
        }
    }

    /// Bytes of GPU memory held (keys, values and the scratch).
    pub fn memory_bytes(&self) -> u64 {
        self.keys.size() + self.values.size() + self.scratch_memory()
    }

    /// Bytes of the sorter's own storage buffers (the scan sums, and the scratch when it
    /// is not lent).
    pub fn scratch_memory(&self) -> u64 {
        let scratch = self.scratch.keys.size() + self.scratch.values.size() + self.scratch.counts.size();
        self.sums.iter().map(|b| b.size()).sum::<u64>() + if self.owns_scratch { scratch } else { 0 }
    }

    /// Records the sort of `keys`/`values` (in place, stable by key).
    pub fn encode(&self, encoder: &mut wgpu::CommandEncoder, timer: Option<&Timer>) {
        encoder.push_debug_group("radix_sort");
        for pass in 0..PASSES as usize {
            let timestamp_writes = timer.and_then(|t| t.writes("radix_sort"));
            let mut cp = encoder.begin_compute_pass(&wgpu::ComputePassDescriptor { label: Some("radix_sort"), timestamp_writes });
            cp.set_pipeline(&self.histogram.pipeline);
            cp.set_bind_group(0, &self.passes[2 * pass + 1], &[]);
            cp.dispatch_workgroups(self.groups.0, self.groups.1, 1);
            for level in &self.levels {
                cp.set_pipeline(&self.scan_blocks.pipeline);
                cp.set_bind_group(0, &level.scan, &[]);
                cp.dispatch_workgroups(level.groups.0, level.groups.1, 1);
            }
            for level in self.levels.iter().rev().skip(1) {
                cp.set_pipeline(&self.add_sums.pipeline);
                cp.set_bind_group(0, &level.add, &[]);
                cp.dispatch_workgroups(level.groups.0, level.groups.1, 1);
            }
            cp.set_pipeline(&self.scatter.pipeline);
            cp.set_bind_group(0, &self.passes[2 * pass], &[]);
            cp.dispatch_workgroups(self.groups.0, self.groups.1, 1);
        }
        encoder.pop_debug_group();
    }

    /// Uploads `keys` and `values`, sorts them on the GPU and reads them back.
    pub fn sort(&self, ctx: &GpuContext, keys: &[u32], values: &[u32]) -> Result<(Vec<u32>, Vec<u32>), Error> {
        assert!(keys.len() == values.len() && keys.len() as u32 <= self.n);
        ctx.queue.write_buffer(&self.keys, 0, bytemuck::cast_slice(keys));
        ctx.queue.write_buffer(&self.values, 0, bytemuck::cast_slice(values));
        // Pad to n with the largest key, which sorts last (stable: after every real key).
        let pad = self.n as usize - keys.len();
        if pad > 0 {
            ctx.queue.write_buffer(&self.keys, keys.len() as u64 * 4, bytemuck::cast_slice(&vec![u32::MAX; pad]));
            ctx.queue.write_buffer(&self.values, values.len() as u64 * 4, bytemuck::cast_slice(&vec![u32::MAX; pad]));
        }
        let mut encoder = ctx.device.create_command_encoder(&wgpu::CommandEncoderDescriptor { label: Some("sort") });
        self.encode(&mut encoder, None);
        ctx.queue.submit([encoder.finish()]);
        let bytes = keys.len() as u64 * 4;
        let k = ctx.read_buffer(&self.keys, bytes.max(4))?;
        let v = ctx.read_buffer(&self.values, bytes.max(4))?;
        let k: Vec<u32> = bytemuck::cast_slice(&k).to_vec();
        let v: Vec<u32> = bytemuck::cast_slice(&v).to_vec();
        Ok((k[..keys.len()].to_vec(), v[..keys.len()].to_vec()))
    }
}

/// Cell start/end ranges over a key space, from key-sorted keys.
pub struct CellRangesGpu {
    pub start: wgpu::Buffer,
    pub end: wgpu::Buffer,
    key_count: u32,
    clear: (Pipeline, wgpu::BindGroup, (u32, u32)),
    find: (Pipeline, wgpu::BindGroup, (u32, u32)),
    _params: wgpu::Buffer,
}

impl CellRangesGpu {
    /// Ranges for `key_count` keys over the `n` sorted keys in `sorted_keys`.
    pub fn new(ctx: &GpuContext, sorted_keys: &wgpu::Buffer, n: u32, key_count: u32, max_groups_x: u32) -> Self {
        let start = storage(ctx, "cell start", key_count as u64);
        let end = storage(ctx, "cell end", key_count as u64);
        Self::with_buffers(ctx, sorted_keys, start, end, n, key_count, max_groups_x)
    }

    /// Ranges written into `start` and `end` (buffers of at least `key_count` words), for
    /// a caller that owns them.
    pub fn with_buffers(
        ctx: &GpuContext,
        sorted_keys: &wgpu::Buffer,
        start: wgpu::Buffer,
        end: wgpu::Buffer,
        n: u32,
        key_count: u32,
        max_groups_x: u32,
    ) -> Self {
        let max_x = max_groups_x.min(ctx.limits.max_compute_workgroups_per_dimension).max(1);
        let params = uniform(ctx, "range params", &RangeParams { n, key_count, ..Default::default() });
        let clear = Pipeline::new(ctx, pipeline("clear_ranges"));
        let find = Pipeline::new(ctx, pipeline("find_ranges"));
        let bound = [&params, sorted_keys, &start, &end];
        let elements = [1, n as u64, key_count as u64, key_count as u64];
        let clear_group = clear.bind(ctx, &bound, &elements);
        let find_group = find.bind(ctx, &bound, &elements);
        let clear_groups = grid_2d(key_count.div_ceil(WORKGROUP_SIZE), max_x);
        let find_groups = grid_2d(n.div_ceil(WORKGROUP_SIZE), max_x);
        Self { start, end, key_count, clear: (clear, clear_group, clear_groups), find: (find, find_group, find_groups), _params: params }
    }

    /// Records clearing and rebuilding the ranges.
    pub fn encode(&self, encoder: &mut wgpu::CommandEncoder, timer: Option<&Timer>) {
        let timestamp_writes = timer.and_then(|t| t.writes("cell_ranges"));
        let mut cp = encoder.begin_compute_pass(&wgpu::ComputePassDescriptor { label: Some("cell_ranges"), timestamp_writes });
        for (p, g, groups) in [&self.clear, &self.find] {
            cp.set_pipeline(&p.pipeline);
            cp.set_bind_group(0, g, &[]);
            cp.dispatch_workgroups(groups.0, groups.1, 1);
        }
    }

    /// Bytes of GPU memory held.
    pub fn memory_bytes(&self) -> u64 {
        self.start.size() + self.end.size()
    }

    /// Reads (start, end) back.
    pub fn read(&self, ctx: &GpuContext) -> Result<(Vec<u32>, Vec<u32>), Error> {
        let bytes = self.key_count.max(1) as u64 * 4;
        let s = ctx.read_buffer(&self.start, bytes)?;
        let e = ctx.read_buffer(&self.end, bytes)?;
        Ok((bytemuck::cast_slice(&s).to_vec(), bytemuck::cast_slice(&e).to_vec()))
    }
}
