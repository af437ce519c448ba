// GPU LSD radix sort of (key, value) pairs, 8 bits per pass (see crates/iisph-gpu/src/sort.rs).
// Each workgroup owns a block of 256 elements. `histogram` counts the digits of its block,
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

const BLOCK: u32 = 256u;
const NO_DIGIT: u32 = 256u;

@group(0) @binding(0) var<uniform> params: SortParams;
@group(0) @binding(1) var<storage, read> keys_in: array<u32>;
@group(0) @binding(2) var<storage, read> values_in: array<u32>;
@group(0) @binding(3) var<storage, read_write> keys_out: array<u32>;
@group(0) @binding(4) var<storage, read_write> values_out: array<u32>;
// Digit counts, then (after the scan) offsets: entry [digit * num_blocks + block].
@group(0) @binding(5) var<storage, read_write> counts: array<u32>;

var<workgroup> local_counts: array<atomic<u32>, 256>;
var<workgroup> digits: array<u32, 256>;

fn block_index(wg: vec3<u32>) -> u32 {
    return wg.x + wg.y * params.groups_x;
}

@compute @workgroup_size(256)
fn histogram(@builtin(workgroup_id) wg: vec3<u32>, @builtin(local_invocation_index) t: u32) {
    let block = block_index(wg);
    atomicStore(&local_counts[t], 0u);
    workgroupBarrier();
    let i = block * BLOCK + t;
    if (block < params.num_blocks && i < params.n) {
        let digit = (keys_in[i] >> params.shift) & 255u;
        atomicAdd(&local_counts[digit], 1u);
    }
    workgroupBarrier();
    if (block < params.num_blocks) {
        counts[t * params.num_blocks + block] = atomicLoad(&local_counts[t]);
    }
}

@compute @workgroup_size(256)
fn scatter(@builtin(workgroup_id) wg: vec3<u32>, @builtin(local_invocation_index) t: u32) {
    let block = block_index(wg);
    let i = block * BLOCK + t;
    let valid = block < params.num_blocks && i < params.n;
    var key = 0u;
    var digit = NO_DIGIT;
    if (valid) {
        key = keys_in[i];
        digit = (key >> params.shift) & 255u;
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
