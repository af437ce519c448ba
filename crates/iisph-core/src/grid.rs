//! The uniform neighbour grid: z-order (Morton) cell keys, key-sorted particles and cell
//! ranges, as in Goswami et al. 2010 and the thesis's GPU version (section 5.2.2).
//!
//! The cell size equals the support radius, so every neighbour of a particle lies in the
//! 27 cells around its own. The grid covers the scene's bounding box (domain plus walls)
//! and headroom above the walls for splashes (`Scene::grid_geometry`).
//!
//! Keys are a *compact* Morton code: the bits of the three cell coordinates are
//! interleaved round-robin, and an axis drops out of the interleaving once its bits are
//! used up. For a cubic grid this is the ordinary Morton code; for an elongated one
//! (a 128 x 8 x 8 channel, say) the key space stays the product of the per-axis
//! power-of-two sizes (8 192 keys) instead of the 2^19 an ordinary code would need. Each
//! axis's contribution is a lookup table (`spread`), so `key = sx[cx] | sy[cy] | sz[cz]`,
//! the same three loads on the CPU and in WGSL.
//!
//! Cell ranges are one array over the key space: particles `first[k]..first[k + 1]` of the
//! sorted order lie in cell `k`.

use crate::exec::{Exec, REDUCE_CHUNK};
use crate::kernel::CubicSpline;
use crate::Error;
use glam::{Vec3, Vec4};

/// Key of a particle that is outside the grid: it sorts after every real key.
pub const INVALID_KEY: u32 = u32::MAX;

/// Most cells along one axis (10 key bits per axis).
pub const MAX_CELLS_PER_AXIS: u32 = 1 << 10;

/// Most keys in a grid (2^27 keys, 512 MiB of cell ranges on the CPU, 1 GiB of start/end on the GPU).
pub const MAX_KEYS: usize = 1 << 27;

/// The grid's placement and its key tables; shared by the fluid and the boundary ranges.
#[derive(Clone, Debug)]
pub struct GridGeometry {
    /// Lower corner of cell (0, 0, 0), metres.
    pub origin: Vec3,
    /// Cell edge length (= support radius), metres.
    pub cell_size: f32,
    inv_cell: f32,
    /// Cells along x, y, z.
    pub dims: [u32; 3],
    /// Per-axis key contributions: `spread[a][c]` is coordinate `c` of axis `a` spread to
    /// its key bits.
    pub spread: [Vec<u32>; 3],
    /// Number of distinct keys (the length of the cell range arrays).
    pub key_count: usize,
}

impl GridGeometry {
    /// A grid of cells of edge `cell_size` covering the box `[min, max]`.
    pub fn new(min: Vec3, max: Vec3, cell_size: f32) -> Result<Self, Error> {
        let extent = (max - min) / cell_size;
        let dims = [extent.x, extent.y, extent.z].map(|e| (e.ceil() as u32).max(1));
        if let Some(d) = dims.iter().find(|&&d| d > MAX_CELLS_PER_AXIS) {
            return Err(Error::Scene(format!(
                "the neighbour grid would need {d} cells along one axis (at most {MAX_CELLS_PER_AXIS}): \
                 the domain is too large for the support radius {cell_size} m"
            )));
        }
        let bits = dims.map(|d| 32 - (d - 1).leading_zeros());
        let mut spread: [Vec<u32>; 3] = dims.map(|d| vec![0u32; d as usize]);
        let mut out_bit = 0u32;
        let mut positions: [Vec<u32>; 3] = Default::default();
        for round in 0..bits.iter().copied().max().unwrap_or(0) {
            for axis in 0..3 {
                if round < bits[axis] {
                    positions[axis].push(out_bit);
                    out_bit += 1;
                }
            }
        }
        for axis in 0..3 {
            for (c, slot) in spread[axis].iter_mut().enumerate() {
                *slot = positions[axis].iter().enumerate().filter(|(bit, _)| c >> bit & 1 == 1).fold(0, |acc, (_, &pos)| acc | 1 << pos);
            }
        }
        let key_count = 1usize << out_bit;
        if key_count > MAX_KEYS {
            return Err(Error::Scene(format!(
                "the neighbour grid would need {key_count} cell keys (at most {MAX_KEYS}): \
                 the domain is too large for the support radius {cell_size} m"
            )));
        }
        Ok(Self { origin: min, cell_size, inv_cell: 1.0 / cell_size, dims, spread, key_count })
    }

    /// Integer cell coordinates of `p` (possibly outside the grid).
    #[inline]
    pub fn cell_coords(&self, p: Vec3) -> [i32; 3] {
        let c = (p - self.origin) * self.inv_cell;
        [floor(c.x), floor(c.y), floor(c.z)]
    }

    /// Key of cell `c`, which must be inside the grid.
    #[inline]
    pub fn key(&self, c: [u32; 3]) -> u32 {
        self.spread[0][c[0] as usize] | self.spread[1][c[1] as usize] | self.spread[2][c[2] as usize]
    }

    /// Key of the cell holding `p`, or [`INVALID_KEY`] if `p` is outside the grid (or NaN).
    #[inline]
    pub fn key_of(&self, p: Vec3) -> u32 {
        if !p.is_finite() {
            return INVALID_KEY;
        }
        let c = self.cell_coords(p);
        if (0..3).all(|a| c[a] >= 0 && (c[a] as u32) < self.dims[a]) {
            self.key([c[0] as u32, c[1] as u32, c[2] as u32])
        } else {
            INVALID_KEY
        }
    }

    /// Whether `p` lies inside the grid.
    #[inline]
    pub fn contains(&self, p: Vec3) -> bool {
        self.key_of(p) != INVALID_KEY
    }

    /// Calls `f(j, x_i - x_j)` for every particle `j` of a key-sorted set with
    /// `|x_i - x_j|^2 < h2`, walking the 27 cells around `p = x_i` in z, y, x order.
    /// The order is fixed, so every path that walks the same set sums in the same order.
    #[inline(always)]
    pub fn for_each_neighbour(&self, ranges: &CellRanges, xs: &[Vec3], p: Vec3, h2: f32, mut f: impl FnMut(usize, Vec3)) {
        self.for_each_cell_range(ranges, self.cell_coords(p), |cell| {
            for (j, &x) in xs[cell.clone()].iter().enumerate() {
                let r = p - x;
                if r.length_squared() < h2 {
                    f(cell.start + j, r);
                }
            }
        });
    }

    /// Calls `f(range)` with the sorted-index range of each of the (up to) 27 cells around
    /// cell `c`, in z, y, x order: the walk's order.
    #[inline(always)]
    fn for_each_cell_range(&self, ranges: &CellRanges, c: [i32; 3], mut f: impl FnMut(std::ops::Range<usize>)) {
        self.for_each_cell_key(c, |k| f(ranges.cell(k)));
    }

    /// Calls `f(key)` for each of the (up to) 27 cells around cell `c`, in z, y, x order.
    #[inline(always)]
    fn for_each_cell_key(&self, c: [i32; 3], mut f: impl FnMut(usize)) {
        let lo = c.map(|v| (v - 1).max(0));
        let hi = [0, 1, 2].map(|a| (c[a] + 1).min(self.dims[a] as i32 - 1));
        for z in lo[2]..=hi[2] {
            let kz = self.spread[2][z as usize];
            for y in lo[1]..=hi[1] {
                let kyz = kz | self.spread[1][y as usize];
                for x in lo[0]..=hi[0] {
                    f((kyz | self.spread[0][x as usize]) as usize);
                }
            }
        }
    }

    /// Whether the 27 cells around cell `c` reach into the box `lo`..`hi`.
    #[inline(always)]
    fn block_meets(&self, c: [i32; 3], lo: Vec3, hi: Vec3) -> bool {
        let c = Vec3::new(c[0] as f32, c[1] as f32, c[2] as f32);
        let (a, b) = (self.origin + (c - 1.0) * self.cell_size, self.origin + (c + 2.0) * self.cell_size);
        a.cmple(hi).all() && b.cmpge(lo).all()
    }
}

/// The candidates of one query cell: the particles of the 27 cells around it, in the walk's
/// order, their positions split by axis so that the distance test over them is a loop over
/// plain `f32` arrays that the compiler vectorises. Gathered once per query cell (about 8
/// particles of `breaking_dam` share one), instead of 27 range look-ups and scattered
/// loads per query particle.
#[derive(Default)]
struct Candidates {
    cell: Option<[i32; 3]>,
    x: Vec<f32>,
    y: Vec<f32>,
    z: Vec<f32>,
    j: Vec<u32>,
}

impl Candidates {
    /// Makes these the candidates of cell `c` of `grid` among `sets`, set after set (kept if
    /// they already are).
    fn gather(&mut self, grid: &GridGeometry, sets: &[Set], c: [i32; 3]) {
        if self.cell == Some(c) {
            return;
        }
        self.cell = Some(c);
        for a in [&mut self.x, &mut self.y, &mut self.z] {
            a.clear();
        }
        self.j.clear();
        for set in sets {
            let mut add = |cell: std::ops::Range<usize>| {
                let ps = &set.x[cell.clone()];
                self.x.extend(ps.iter().map(|p| p.x));
                self.y.extend(ps.iter().map(|p| p.y));
                self.z.extend(ps.iter().map(|p| p.z));
                self.j.extend(set.offset + cell.start as u32..set.offset + cell.end as u32);
            };
            match set.cells {
                Cells::Ranges(ranges) => grid.for_each_cell_range(ranges, c, add),
                Cells::Sorted { keys, lo, hi } => {
                    if grid.block_meets(c, lo, hi) {
                        grid.for_each_cell_key(c, |k| {
                            let first = keys.partition_point(|&key| (key as usize) < k);
                            let end = first + keys[first..].partition_point(|&key| key as usize == k);
                            add(first..end);
                        });
                    }
                }
            }
        }
        // Padding to whole groups (of the widest select), never within reach.
        let padded = self.j.len().next_multiple_of(AVX2_LANES);
        for a in [&mut self.x, &mut self.y, &mut self.z] {
            a.resize(padded, f32::INFINITY);
        }
        self.j.resize(padded, 0);
    }

    /// Appends to `index` and `d2_out` the candidates within `|p - x_j|^2 < h2`, in order.
    /// The squared distance is computed as the walk computes it (`(p - x_j).length_squared()`,
    /// the same operations in the same order), so the lists are the walk's, bit for bit.
    /// Candidates go in groups of [`LANES`]: the distances of a group are one vector
    /// operation, its hits a bit mask, and only the hits (about one in seven) cost a store.
    #[inline(always)]
    fn select(&self, p: Vec3, h2: f32, avx2: bool, index: &mut Vec<u32>, d2_out: &mut Vec<f32>) {
        #[cfg(target_arch = "x86_64")]
        if avx2 {
            // SAFETY: `avx2` is true only where the CPU has AVX2 (`has_avx2`).
            return unsafe { self.select_avx2(p, h2, index, d2_out) };
        }
        let _ = avx2;
        let (px, py, pz, h2) = (Vec4::splat(p.x), Vec4::splat(p.y), Vec4::splat(p.z), Vec4::splat(h2));
        for g in (0..self.j.len()).step_by(LANES) {
            let lanes = |a: &[f32]| Vec4::from_slice(&a[g..g + LANES]);
            let (dx, dy, dz) = (px - lanes(&self.x), py - lanes(&self.y), pz - lanes(&self.z));
            let d2 = dx * dx + dy * dy + dz * dz;
            let mut hits = d2.cmplt(h2).bitmask();
            while hits != 0 {
                let l = hits.trailing_zeros() as usize;
                index.push(self.j[g + l]);
                d2_out.push(d2[l]);
                hits &= hits - 1;
            }
        }
    }
}

/// Candidates per distance-test group of [`Candidates::select`]: 4 (SSE2, the baseline),
/// or 8 where the CPU has AVX2 (`select_avx2`).
const LANES: usize = 4;
const AVX2_LANES: usize = 8;

/// Whether [`Candidates::select`] may take its AVX2 path (detected once, at run time: the
/// binary stays baseline x86-64).
fn has_avx2() -> bool {
    #[cfg(target_arch = "x86_64")]
    {
        std::arch::is_x86_feature_detected!("avx2")
    }
    #[cfg(not(target_arch = "x86_64"))]
    {
        false
    }
}

impl Candidates {
    /// [`Candidates::select`] on groups of 8 in AVX2 registers: the same squared
    /// distances, `(dx dx + dy dy) + dz dz` as glam's `length_squared` sums them, so the
    /// same hits in the same order.
    #[cfg(target_arch = "x86_64")]
    #[target_feature(enable = "avx2")]
    unsafe fn select_avx2(&self, p: Vec3, h2: f32, index: &mut Vec<u32>, d2_out: &mut Vec<f32>) {
        use std::arch::x86_64::*;
        let (px, py, pz, h2) = (_mm256_set1_ps(p.x), _mm256_set1_ps(p.y), _mm256_set1_ps(p.z), _mm256_set1_ps(h2));
        let n = self.j.len();
        debug_assert!(n.is_multiple_of(AVX2_LANES) && self.x.len() == n && self.y.len() == n && self.z.len() == n);
        let mut d2s = [0.0f32; AVX2_LANES];
        for g in (0..n).step_by(AVX2_LANES) {
            // SAFETY: g + 8 <= n, the length of x, y and z (padded to whole groups).
            let (x, y, z) = unsafe {
                (_mm256_loadu_ps(self.x.as_ptr().add(g)), _mm256_loadu_ps(self.y.as_ptr().add(g)), _mm256_loadu_ps(self.z.as_ptr().add(g)))
            };
            let (dx, dy, dz) = (_mm256_sub_ps(px, x), _mm256_sub_ps(py, y), _mm256_sub_ps(pz, z));
            let d2 = _mm256_add_ps(_mm256_add_ps(_mm256_mul_ps(dx, dx), _mm256_mul_ps(dy, dy)), _mm256_mul_ps(dz, dz));
            let mut hits = _mm256_movemask_ps(_mm256_cmp_ps::<_CMP_LT_OQ>(d2, h2)) as u32;
            if hits == 0 {
                continue;
            }
            // SAFETY: d2s holds 8 floats.
            unsafe { _mm256_storeu_ps(d2s.as_mut_ptr(), d2) };
            while hits != 0 {
                let l = hits.trailing_zeros() as usize;
                index.push(self.j[g + l]);
                d2_out.push(d2s[l]);
                hits &= hits - 1;
            }
        }
    }
}

/// `v.floor() as i32` without the library call that `floor` is on the baseline x86-64
/// target (no SSE4.1): truncate, then step down where that rounded a negative value up.
/// The same value for every `v` (NaN gives 0, out-of-range values saturate, as `as` does).
#[inline(always)]
fn floor(v: f32) -> i32 {
    let t = v as i32;
    t.saturating_sub(((t as f32) > v) as i32)
}

/// Cell ranges of one key-sorted particle set, in one table: the particles of cell `k` are
/// `first[k]..first[k + 1]` of the sorted order (`first[k]` is the first particle whose key
/// is `k` or more), so an empty cell is an empty range and the table needs one entry per
/// key and one more, half of a start/end pair per key.
#[derive(Clone, Debug, Default)]
pub struct CellRanges {
    first: Vec<u32>,
}

impl CellRanges {
    /// Empty ranges for `key_count` keys.
    pub fn new(key_count: usize) -> Self {
        Self { first: vec![0; key_count + 1] }
    }

    /// Sorts `x` by cell key (stably; points outside the grid last) and returns its
    /// ranges: a key-sorted set made once (the boundary, tools, tests). The solver's
    /// fluid is sorted each step through its own keys instead.
    pub fn sort(grid: &GridGeometry, x: &mut [Vec3]) -> Self {
        x.sort_by_cached_key(|&p| grid.key_of(p));
        let mut ranges = Self::new(grid.key_count);
        ranges.build(Exec::Seq, x.len(), |i| grid.key_of(x[i]));
        ranges
    }

    /// Rebuilds the ranges from the `n` keys `key(i)` in ascending order (keys past the
    /// grid, [`INVALID_KEY`] and the solver's markers, sort last and end the table), on
    /// `exec` over chunks of them: the chunk holding the first particle of key k or more
    /// writes `first[k]`, so each chunk fills its own run of the table, from one past the
    /// key before it to its last key (one sequential pass over n and the table was 1-3 ms
    /// at 1 M particles: the part of a step that more threads do not shorten).
    pub fn build(&mut self, exec: Exec, n: usize, key: impl Fn(usize) -> u32 + Sync) {
        let keys = self.first.len() - 1;
        // Keys past the grid (INVALID_KEY and the solver's own markers) sort last.
        let (mut lo, mut hi) = (0, n);
        while lo < hi {
            let mid = (lo + hi) / 2;
            if (key(mid) as usize) < keys {
                lo = mid + 1;
            } else {
                hi = mid;
            }
        }
        let in_grid = lo;
        const CHUNK: usize = 4096;
        let mut runs = Vec::new();
        let mut rest = &mut self.first[..];
        let mut table_at = 0;
        for a in (0..in_grid).step_by(CHUNK) {
            let b = (a + CHUNK).min(in_grid);
            let end = key(b - 1) as usize + 1;
            let (run, tail) = rest.split_at_mut(end - table_at);
            runs.push((a..b, table_at, run));
            (rest, table_at) = (tail, end);
        }
        rest.fill(in_grid as u32);
        exec.for_each(runs, |(particles, start, run)| {
            let mut next = start;
            for i in particles {
                let k = key(i) as usize;
                if k >= next {
                    run[next - start..=k - start].fill(i as u32);
                    next = k + 1;
                }
            }
        });
    }

    /// The sorted-index range of the particles in cell `key`.
    #[inline(always)]
    pub fn cell(&self, key: usize) -> std::ops::Range<usize> {
        self.first[key] as usize..self.first[key + 1] as usize
    }

    /// The ranges as start and end tables, one entry per key (the GPU's layout).
    pub fn start_end(&self) -> (Vec<u32>, Vec<u32>) {
        (self.first[..self.first.len() - 1].to_vec(), self.first[1..].to_vec())
    }

    /// Bytes held.
    pub fn memory_bytes(&self) -> usize {
        self.first.capacity() * 4
    }
}

/// A key-sorted particle set and how its cells are found, whose indices count from
/// `offset` in the lists built over it ([`NeighbourList::build_sets`]).
#[derive(Clone, Copy, Debug)]
pub struct Set<'a> {
    pub cells: Cells<'a>,
    pub x: &'a [Vec3],
    pub offset: u32,
}

/// How a [`Set`]'s cells are found.
#[derive(Clone, Copy, Debug)]
pub enum Cells<'a> {
    /// Its cell ranges (a table over the key space).
    Ranges(&'a CellRanges),
    /// Its particles' keys in order, searched (a small set, re-sorted every step: the
    /// moving boundary, whose table would cost a pass over the key space each step), and
    /// the box its particles lie in: query cells whose 27 cells miss it search nothing.
    Sorted { keys: &'a [u32], lo: Vec3, hi: Vec3 },
}

/// Neighbour lists in compressed rows, in blocks of [`REDUCE_CHUNK`] query particles: the
/// neighbours of query particle `i` are a row of its block, in the order of the 27-cell
/// walk, each with its kernel-gradient coefficient (`grad W = c r`,
/// [`CubicSpline::grad_coef`]). Built once per step (positions do not change between the
/// density pass and integration), they replace the ~13 cell walks of a step with list
/// scans: the walk tests about 7 candidates per neighbour (27 cells of h^3 against a ball
/// of 4.2 h^3), the lists none. Each block is built by one task into arrays it keeps from
/// step to step, so once the lists have grown a build allocates only the candidate buffers
/// (a few kB a block), and nothing is merged or copied after it.
#[derive(Clone, Debug, Default)]
pub struct NeighbourList {
    blocks: Vec<Rows>,
}

/// The rows of one block: row `r` is `index[start[r]..start[r + 1]]` (and `coef`).
#[derive(Clone, Debug, Default)]
struct Rows {
    start: Vec<u32>,
    index: Vec<u32>,
    coef: Vec<f32>,
}

impl Rows {
    /// Rebuilds the rows of the `query` points among the key-sorted `sets`.
    fn build(&mut self, grid: &GridGeometry, sets: &[Set], query: &[Vec3], h2: f32, kernel: &CubicSpline) {
        self.start.clear();
        self.start.push(0);
        self.index.clear();
        self.coef.clear();
        let mut candidates = Candidates::default();
        let avx2 = has_avx2();
        for &p in query {
            candidates.gather(grid, sets, grid.cell_coords(p));
            // Room for every candidate, so the row's pushes never reallocate; growth by an
            // eighth at a time, not doubling, since the capacity is kept.
            let room = candidates.j.len();
            self.index.make_room(room);
            self.coef.make_room(room);
            candidates.select(p, h2, avx2, &mut self.index, &mut self.coef);
            self.start.push(self.index.len() as u32);
        }
        // The squared distances become coefficients in one loop over the block (vectorised).
        for c in &mut self.coef {
            *c = kernel.grad_coef_d2(*c);
        }
    }
}

/// Spare capacity for `n` more elements, growing by at least an eighth.
trait Reserve {
    fn make_room(&mut self, n: usize);
}

impl<T> Reserve for Vec<T> {
    fn make_room(&mut self, n: usize) {
        if self.capacity() - self.len() < n {
            self.reserve_exact(n.max(self.len() / 8));
        }
    }
}

impl NeighbourList {
    /// `n` rows with no neighbours.
    pub fn empty(n: usize) -> Self {
        let rows = |len: usize| Rows { start: vec![0; len + 1], ..Default::default() };
        Self { blocks: (0..n).step_by(REDUCE_CHUNK).map(|b| rows(REDUCE_CHUNK.min(n - b))).collect() }
    }

    /// Rebuilds the lists of the `query` points among the key-sorted `set` (with its
    /// `ranges`), for `|x_q - x_s|^2 < h2`, with each pair's gradient coefficient.
    #[allow(clippy::too_many_arguments)]
    pub fn build(
        &mut self,
        exec: Exec,
        grid: &GridGeometry,
        ranges: &CellRanges,
        set: &[Vec3],
        query: &[Vec3],
        h2: f32,
        kernel: &CubicSpline,
    ) {
        self.build_sets(exec, grid, &[Set { cells: Cells::Ranges(ranges), x: set, offset: 0 }], query, h2, kernel);
    }

    /// [`Self::build`] among several key-sorted sets at once (the still and the moving
    /// boundary): each row holds set after set, indices offset by each set's `offset`.
    pub fn build_sets(&mut self, exec: Exec, grid: &GridGeometry, sets: &[Set], query: &[Vec3], h2: f32, kernel: &CubicSpline) {
        self.blocks.resize_with(query.len().div_ceil(REDUCE_CHUNK), Default::default);
        let jobs: Vec<_> = self.blocks.iter_mut().zip(query.chunks(REDUCE_CHUNK)).collect();
        exec.for_each(jobs, |(rows, query)| rows.build(grid, sets, query, h2, kernel));
    }

    /// The neighbours of query particle `i`.
    #[inline(always)]
    pub fn of(&self, i: usize) -> &[u32] {
        self.row(i).0
    }

    /// The neighbours of query particle `i` and their gradient coefficients.
    #[inline(always)]
    pub fn row(&self, i: usize) -> (&[u32], &[f32]) {
        let (rows, r) = (&self.blocks[i / REDUCE_CHUNK], i % REDUCE_CHUNK);
        let range = rows.start[r] as usize..rows.start[r + 1] as usize;
        (&rows.index[range.clone()], &rows.coef[range])
    }

    /// Query particles.
    pub fn len(&self) -> usize {
        self.blocks.iter().map(|b| b.start.len() - 1).sum()
    }

    /// Whether there are no query particles.
    pub fn is_empty(&self) -> bool {
        self.len() == 0
    }

    /// Neighbour pairs in all rows.
    pub fn pairs(&self) -> usize {
        self.blocks.iter().map(|b| b.index.len()).sum()
    }

    /// Bytes held.
    pub fn memory_bytes(&self) -> usize {
        self.blocks.iter().map(|b| (b.start.capacity() + b.index.capacity() + b.coef.capacity()) * 4).sum()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn keys_are_a_bijection_onto_the_key_space_of_a_cube() {
        let g = GridGeometry::new(Vec3::ZERO, Vec3::splat(8.0), 1.0).unwrap();
        assert_eq!(g.key_count, 512);
        let mut seen = vec![false; g.key_count];
        for z in 0..8 {
            for y in 0..8 {
                for x in 0..8 {
                    let k = g.key([x, y, z]) as usize;
                    assert!(!seen[k]);
                    seen[k] = true;
                }
            }
        }
        // Ordinary Morton order on a cube: x is the lowest bit.
        assert_eq!(g.key([1, 0, 0]), 1);
        assert_eq!(g.key([0, 1, 0]), 2);
        assert_eq!(g.key([0, 0, 1]), 4);
        assert_eq!(g.key([7, 7, 7]), 511);
    }

    #[test]
    fn elongated_grid_keeps_a_compact_key_space() {
        let g = GridGeometry::new(Vec3::ZERO, Vec3::new(128.0, 8.0, 5.0), 1.0).unwrap();
        assert_eq!(g.dims, [128, 8, 5]);
        assert_eq!(g.key_count, 128 * 8 * 8);
        let mut keys: Vec<u32> =
            (0..128).flat_map(|x| (0..8).flat_map(move |y| (0..5).map(move |z| [x, y, z]))).map(|c| g.key(c)).collect();
        let n = keys.len();
        keys.sort_unstable();
        keys.dedup();
        assert_eq!(keys.len(), n, "keys collide");
        assert!(*keys.last().unwrap() < g.key_count as u32);
    }

    #[test]
    fn points_outside_get_the_invalid_key() {
        let g = GridGeometry::new(Vec3::ZERO, Vec3::ONE, 0.25).unwrap();
        assert_eq!(g.key_of(Vec3::splat(-0.01)), INVALID_KEY);
        assert_eq!(g.key_of(Vec3::new(0.5, 1.01, 0.5)), INVALID_KEY);
        assert_eq!(g.key_of(Vec3::NAN), INVALID_KEY);
        assert_ne!(g.key_of(Vec3::splat(0.99)), INVALID_KEY);
    }

    /// Point `i` of a deterministic scatter over the unit cube (a Weyl sequence).
    fn weyl(i: usize) -> Vec3 {
        let f = |a: f32| (i as f32 * a).fract();
        Vec3::new(f(0.754_877_7), f(0.569_840_3), f(0.367_812_3))
    }

    /// The 27-cell walk finds exactly the particles a brute-force search finds.
    #[test]
    fn neighbour_walk_equals_brute_force() {
        let g = GridGeometry::new(Vec3::ZERO, Vec3::new(2.0, 1.0, 1.5), 0.2).unwrap();
        let mut xs: Vec<Vec3> = (0..2000).map(|i| Vec3::new(2.0, 1.0, 1.5) * weyl(i)).collect();
        let ranges = CellRanges::sort(&g, &mut xs);
        let h2 = 0.2f32 * 0.2;
        for &p in xs.iter().step_by(37) {
            let mut found = Vec::new();
            g.for_each_neighbour(&ranges, &xs, p, h2, |j, _| found.push(j));
            found.sort_unstable();
            let brute: Vec<usize> = (0..xs.len()).filter(|&j| (p - xs[j]).length_squared() < h2).collect();
            assert_eq!(found, brute);
        }
    }

    /// The lists hold, row by row, what the walk finds, in the walk's order, with the
    /// walk's gradient coefficients to the bit, on both policies (the lattice has cells of
    /// 0 to 20 particles, so groups of candidates end part-filled).
    #[test]
    fn lists_are_the_walk() {
        let g = GridGeometry::new(Vec3::ZERO, Vec3::new(1.0, 0.6, 0.8), 0.1).unwrap();
        // Denser towards y = 0: a second Weyl factor on y.
        let mut xs: Vec<Vec3> = (0..3000).map(|i| Vec3::new(1.0, 0.6 * (i as f32 * 0.1234).fract(), 0.8) * weyl(i)).collect();
        let ranges = CellRanges::sort(&g, &mut xs);
        let kernel = CubicSpline::new(0.1);
        let query = &xs[..1700];
        for exec in [Exec::Seq, Exec::Rayon] {
            let mut lists = NeighbourList::default();
            lists.build(exec, &g, &ranges, &xs, query, kernel.h2(), &kernel);
            assert_eq!(lists.len(), query.len());
            let mut pairs = 0;
            for (i, &p) in query.iter().enumerate() {
                let (mut index, mut coef) = (Vec::new(), Vec::new());
                g.for_each_neighbour(&ranges, &xs, p, kernel.h2(), |j, r| {
                    index.push(j as u32);
                    coef.push(kernel.grad_coef(r).to_bits());
                });
                let (li, lc) = lists.row(i);
                assert_eq!(li, &index[..], "row {i}");
                assert_eq!(lc.iter().map(|c| c.to_bits()).collect::<Vec<_>>(), coef, "row {i}");
                pairs += index.len();
            }
            assert_eq!(lists.pairs(), pairs);
            assert!(pairs > 20 * query.len(), "{pairs}");
        }
    }

    /// The AVX2 select (where this CPU has it; the lists above then take it) and the SSE2
    /// one give the same hits with the same squared distances, to the bit, in the same
    /// order, so the lists do not depend on the CPU that builds them.
    #[test]
    fn both_selects_agree() {
        let g = GridGeometry::new(Vec3::ZERO, Vec3::new(1.0, 0.6, 0.8), 0.1).unwrap();
        let mut xs: Vec<Vec3> = (0..3000).map(|i| Vec3::new(1.0, 0.6, 0.8) * weyl(i)).collect();
        let ranges = CellRanges::sort(&g, &mut xs);
        if !has_avx2() {
            eprintln!("this CPU has no AVX2: the SSE2 select alone is tested (lists_are_the_walk)");
            return;
        }
        let mut c = Candidates::default();
        let mut hits = 0;
        for &p in &xs[..1000] {
            c.gather(&g, &[Set { cells: Cells::Ranges(&ranges), x: &xs, offset: 0 }], g.cell_coords(p));
            let run = |avx2| {
                let (mut index, mut d2) = (Vec::new(), Vec::new());
                c.select(p, 0.01, avx2, &mut index, &mut d2);
                (index, d2.iter().map(|v| v.to_bits()).collect::<Vec<_>>())
            };
            let (sse, avx) = (run(false), run(true));
            assert_eq!(sse, avx, "at {p}");
            hits += sse.0.len();
        }
        assert!(hits > 10_000, "{hits}");
    }

    /// The table is its definition, `first[k]` = the count of in-grid keys below k, on
    /// both policies: keys with repeats, runs of empty cells, keys past the grid at the
    /// end, chunks that share one key.
    #[test]
    fn cell_ranges_are_counts_of_smaller_keys() {
        for (n, spread, past) in [(0, 1, 0), (5, 3, 2), (10_000, 1, 0), (20_000, 7, 300), (9_000, 0, 10)] {
            let key_count = n * spread + 5;
            let mut keys: Vec<u32> = (0..n).map(|i| ((i * spread) as f32 * (0.5 + 0.5 * weyl(i).x)) as u32).collect();
            keys.sort();
            let expected: Vec<u32> = (0..=key_count as u32).map(|k| keys.partition_point(|&key| key < k) as u32).collect();
            keys.extend(std::iter::repeat_n(INVALID_KEY, past));
            for exec in [Exec::Seq, Exec::Rayon] {
                let mut r = CellRanges::new(key_count);
                r.first.fill(u32::MAX);
                r.build(exec, keys.len(), |i| keys[i]);
                assert_eq!(r.first, expected, "n {n}, spread {spread}, {past} past the grid, {exec:?}");
            }
        }
    }

    #[test]
    fn cell_ranges_cover_empty_cells_and_stop_at_invalid_keys() {
        let mut r = CellRanges::new(8);
        let keys = [1, 1, 3, 3, 3, 6, INVALID_KEY, INVALID_KEY];
        r.build(Exec::Seq, keys.len(), |i| keys[i]);
        let cells: Vec<_> = (0..8).map(|k| r.cell(k)).collect();
        assert_eq!(cells, [0..0, 0..2, 2..2, 2..5, 5..5, 5..5, 5..6, 6..6]);
        r.build(Exec::Seq, 2, |i| [0, 7][i]);
        assert_eq!((r.cell(0), r.cell(3), r.cell(7)), (0..1, 1..1, 1..2));
        let (start, end) = r.start_end();
        assert_eq!((start.len(), &start[..2], &end[6..]), (8, &[0, 1][..], &[1, 2][..]));
    }

    #[test]
    fn floor_is_floor() {
        for v in [
            0.0f32,
            -0.0,
            0.5,
            -0.5,
            1.0,
            -1.0,
            2.999_999_8,
            -2.999_999_8,
            1e9,
            -1e9,
            3e9,
            -3e9,
            f32::NAN,
            f32::INFINITY,
            f32::NEG_INFINITY,
        ] {
            assert_eq!(floor(v), v.floor() as i32, "{v}");
        }
    }

    #[test]
    fn oversized_domain_is_an_error() {
        let e = GridGeometry::new(Vec3::ZERO, Vec3::splat(2000.0), 1.0).unwrap_err();
        assert!(e.to_string().contains("too large"), "{e}");
    }
}
