// requires: common.wgsl
// The workgroup tree reduction, written once (compute_density, compute_pressure, solve):
// every thread's Partial (a sum, a largest value and a count) folded pairwise, halving
// the stride from WORKGROUP_SIZE / 2, so the result is bitwise the same on every run and
// every adapter. Call it from all threads of the workgroup (uniform control flow).

struct Partial {
    sum: f32,
    largest: f32,
    count: u32,
}

var<workgroup> tree: array<Partial, WORKGROUP_SIZE>;

// The workgroup's total of `mine` (thread t's share): sums and counts added, the largest
// kept; every thread gets it.
fn tree_reduce(t: u32, mine: Partial) -> Partial {
    tree[t] = mine;
    for (var offset = WORKGROUP_SIZE / 2u; offset > 0u; offset = offset / 2u) {
        workgroupBarrier();
        if (t < offset) {
            let a = tree[t];
            let b = tree[t + offset];
            tree[t] = Partial(a.sum + b.sum, max(a.largest, b.largest), a.count + b.count);
        }
    }
    workgroupBarrier();
    return tree[0];
}
