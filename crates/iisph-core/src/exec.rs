//! How a pass runs: one loop body, run sequentially or on rayon's thread pool.
//!
//! Every solver pass is a closure `i -> value` over particle indices. [`Exec`] maps it over
//! the output slice either with a plain loop or with rayon; both write the same values,
//! since each output depends only on `i` and on inputs no pass writes while reading.
//! Reductions are summed in fixed chunks of [`REDUCE_CHUNK`] particles, each chunk in
//! index order, and the chunk sums then in chunk order, on both paths: the sequential and
//! rayon solvers stay bitwise equal (a rayon `sum()` would not: its tree depends on the
//! work stealing).

use rayon::prelude::*;

/// Particles per reduction chunk (fixed, so reductions do not depend on thread count).
pub const REDUCE_CHUNK: usize = 512;

/// Indices per rayon task: small enough to balance, large enough to amortise scheduling.
const MIN_TASK: usize = 512;

/// The execution policy of a solver.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Exec {
    /// One thread, plain loops.
    Seq,
    /// Rayon's global thread pool.
    Rayon,
}

/// A value combined over particles: associative, with an identity (`Default`).
pub trait Reduce: Copy + Default + Send {
    /// Combines two partial results; `self` covers lower indices than `other`.
    fn merge(self, other: Self) -> Self;
}

impl Reduce for () {
    fn merge(self, _: Self) -> Self {}
}

/// Sum (f64) and maximum (f32) of a per-particle quantity, plus how many particles counted.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct SumMax {
    pub sum: f64,
    pub max: f32,
    pub count: u32,
}

impl SumMax {
    /// One particle's contribution.
    pub fn of(value: f32) -> Self {
        Self { sum: value as f64, max: value, count: 1 }
    }

    /// The mean over the particles counted (0 for none).
    pub fn mean(&self) -> f32 {
        if self.count == 0 {
            0.0
        } else {
            (self.sum / self.count as f64) as f32
        }
    }
}

impl Reduce for SumMax {
    fn merge(self, o: Self) -> Self {
        Self { sum: self.sum + o.sum, max: self.max.max(o.max), count: self.count + o.count }
    }
}

impl Exec {
    /// `out[i] = f(i)` for every i.
    pub fn fill<T: Send>(self, out: &mut [T], f: impl Fn(usize) -> T + Sync) {
        match self {
            Exec::Seq => out.iter_mut().enumerate().for_each(|(i, o)| *o = f(i)),
            Exec::Rayon => out.par_iter_mut().with_min_len(MIN_TASK).enumerate().for_each(|(i, o)| *o = f(i)),
        }
    }

    /// `out[i] = f(&out[i])` for every i.
    pub fn map_in_place<T: Send + Sync>(self, out: &mut [T], f: impl Fn(&T) -> T + Sync) {
        match self {
            Exec::Seq => out.iter_mut().for_each(|o| *o = f(o)),
            Exec::Rayon => out.par_iter_mut().with_min_len(MIN_TASK).for_each(|o| *o = f(o)),
        }
    }

    /// `(a[i], b[i]) = f(i)` for every i; `a` and `b` have the same length.
    pub fn fill2<A: Send, B: Send>(self, a: &mut [A], b: &mut [B], f: impl Fn(usize) -> (A, B) + Sync) {
        assert_eq!(a.len(), b.len());
        let body = |(i, (a, b)): (usize, (&mut A, &mut B))| (*a, *b) = f(i);
        match self {
            Exec::Seq => a.iter_mut().zip(b.iter_mut()).enumerate().for_each(body),
            Exec::Rayon => a.par_iter_mut().zip(b.par_iter_mut()).with_min_len(MIN_TASK).enumerate().for_each(body),
        }
    }

    /// `(out[i], r_i) = f(i)` for every i, returning the merge of all `r_i` in the fixed
    /// chunk order described in the module docs.
    pub fn fill_reduce<T: Send, R: Reduce>(self, out: &mut [T], f: impl Fn(usize) -> (T, R) + Sync) -> R {
        let chunk = |(c, slice): (usize, &mut [T])| {
            let base = c * REDUCE_CHUNK;
            slice.iter_mut().enumerate().fold(R::default(), |acc, (k, o)| {
                let (v, r) = f(base + k);
                *o = v;
                acc.merge(r)
            })
        };
        let partial: Vec<R> = match self {
            Exec::Seq => out.chunks_mut(REDUCE_CHUNK).enumerate().map(chunk).collect(),
            Exec::Rayon => out.par_chunks_mut(REDUCE_CHUNK).enumerate().map(chunk).collect(),
        };
        partial.into_iter().fold(R::default(), R::merge)
    }

    /// Like [`Exec::fill_reduce`] with two outputs.
    pub fn fill2_reduce<A: Send, B: Send, R: Reduce>(self, a: &mut [A], b: &mut [B], f: impl Fn(usize) -> (A, B, R) + Sync) -> R {
        assert_eq!(a.len(), b.len());
        let chunk = |(c, (sa, sb)): (usize, (&mut [A], &mut [B]))| {
            let base = c * REDUCE_CHUNK;
            sa.iter_mut().zip(sb.iter_mut()).enumerate().fold(R::default(), |acc, (k, (oa, ob))| {
                let (va, vb, r) = f(base + k);
                *oa = va;
                *ob = vb;
                acc.merge(r)
            })
        };
        let partial: Vec<R> = match self {
            Exec::Seq => a.chunks_mut(REDUCE_CHUNK).zip(b.chunks_mut(REDUCE_CHUNK)).enumerate().map(chunk).collect(),
            Exec::Rayon => a.par_chunks_mut(REDUCE_CHUNK).zip(b.par_chunks_mut(REDUCE_CHUNK)).enumerate().map(chunk).collect(),
        };
        partial.into_iter().fold(R::default(), R::merge)
    }

    /// `f` over consecutive index ranges of [`REDUCE_CHUNK`] covering `0..n`, results in
    /// range order.
    pub fn map_chunks<T: Send>(self, n: usize, f: impl Fn(std::ops::Range<usize>) -> T + Sync) -> Vec<T> {
        let chunks = n.div_ceil(REDUCE_CHUNK);
        let range = |c: usize| c * REDUCE_CHUNK..((c + 1) * REDUCE_CHUNK).min(n);
        match self {
            Exec::Seq => (0..chunks).map(|c| f(range(c))).collect(),
            Exec::Rayon => (0..chunks).into_par_iter().map(|c| f(range(c))).collect(),
        }
    }

    /// `f(item)` for every item, in any order.
    pub fn for_each<T: Send>(self, items: Vec<T>, f: impl Fn(T) + Sync + Send) {
        match self {
            Exec::Seq => items.into_iter().for_each(f),
            Exec::Rayon => items.into_par_iter().for_each(f),
        }
    }

    /// Sorts distinct keys ascending (unstable, which is safe because they are distinct).
    pub fn sort_distinct<T: Ord + Send>(self, keys: &mut [T]) {
        match self {
            Exec::Seq => keys.sort_unstable(),
            Exec::Rayon => keys.par_sort_unstable(),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn reductions_are_bitwise_equal_across_policies() {
        let n = 3 * REDUCE_CHUNK + 17;
        let f = |i: usize| {
            let v = ((i as f32) * 0.618_034).fract() * 1e-3 + 1e3 * (i % 7) as f32;
            (v, SumMax::of(v))
        };
        let mut a = vec![0.0f32; n];
        let mut b = vec![0.0f32; n];
        let ra = Exec::Seq.fill_reduce(&mut a, f);
        let rb = Exec::Rayon.fill_reduce(&mut b, f);
        assert_eq!(a, b);
        assert_eq!(ra.sum.to_bits(), rb.sum.to_bits());
        assert_eq!(ra.max, rb.max);
        assert_eq!(ra.count as usize, n);
    }
}
