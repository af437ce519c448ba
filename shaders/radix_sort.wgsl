// GPU LSD radix sort of (key, value) pairs, 8 bits per pass (see crates/iisph-gpu/src/sort.rs).
// Each workgroup owns a block of SORT_BLOCK elements. `histogram` counts the digits of its block,
// the digit counts are scanned (prefix_scan.wgsl) in digit-major order, and `scatter`
// writes each element to its digit's offset plus its rank among equal digits of lower
// index in the block, so every pass is stable and the sort equals a stable CPU sort.

struct SortParams {
    n: u32,
    shift: u32,
    num_blocks: u32,
    // Workgroups along x of the 2D dispatch (dispatches are limited to 65 535 per axis).
    groups_x: u32,
}

// Digits run 0..SORT_BLOCK (RADIX_BITS bits); this marks a thread without an element.
const NO_DIGIT: u32 = SORT_BLOCK;

@group(0) @binding(0) var<uniform> params: SortParams;
@group(0) @binding(1) var<storage, read> keys_in: array<u32>;
@group(0) @binding(2) var<storage, read> values_in: array<u32>;
@group(0) @binding(3) var<storage, read_write> keys_out: array<u32>;
@group(0) @binding(4) var<storage, read_write> values_out: array<u32>;
// Digit counts, then (after the scan) offsets: entry [digit * num_blocks + block].
@group(0) @binding(5) var<storage, read_write> counts: array<u32>;

var<workgroup> local_counts: array<atomic<u32>, SORT_BLOCK>;
var<workgroup> digits: array<u32, SORT_BLOCK>;

fn block_index(wg: vec3<u32>) -> u32 {
    return wg.x + wg.y * params.groups_x;
}

@compute @workgroup_size(SORT_BLOCK)
fn histogram(@builtin(workgroup_id) wg: vec3<u32>, @builtin(local_invocation_index) t: u32) {
    let block = block_index(wg);
    atomicStore(&local_counts[t], 0u);
    workgroupBarrier();
    let i = block * SORT_BLOCK + t;
    if (block < params.num_blocks && i < params.n) {
        let digit = (keys_in[i] >> params.shift) & (SORT_BLOCK - 1u);
        atomicAdd(&local_counts[digit], 1u);
    }
    workgroupBarrier();
    if (block < params.num_blocks) {
        counts[t * params.num_blocks + block] = atomicLoad(&local_counts[t]);
    }
}

@compute @workgroup_size(SORT_BLOCK)
fn scatter(@builtin(workgroup_id) wg: vec3<u32>, @builtin(local_invocation_index) t: u32) {
    let block = block_index(wg);
    let i = block * SORT_BLOCK + t;
    let valid = block < params.num_blocks && i < params.n;
    var key = 0u;
    var digit = NO_DIGIT;
    if (valid) {
        key = keys_in[i];
        digit = (key >> params.shift) & (SORT_BLOCK - 1u);
    }
    digits[t] = digit;
    workgroupBarrier();
    if (!valid) {
        return;
    }
    var rank = 0u;
    for (var s = 0u; s < t; s = s + 1u) {
        rank = rank + select(0u, 1u, digits[s] == digit);
    }
    let dst = counts[digit * params.num_blocks + block] + rank;
    keys_out[dst] = key;
    values_out[dst] = values_in[i];
}
