// Exclusive prefix sum of u32, in blocks of SORT_BLOCK (see crates/iisph-gpu/src/sort.rs):
// `scan_blocks` scans each block in workgroup memory and writes the block's total to
// `sums`; the sums are scanned the same way (recursively, by the caller), and `add_sums`
// adds each block's scanned sum to its elements.

struct ScanParams {
    len: u32,
    groups_x: u32,
}

@group(0) @binding(0) var<uniform> params: ScanParams;
@group(0) @binding(1) var<storage, read_write> data: array<u32>;
@group(0) @binding(2) var<storage, read_write> sums: array<u32>;

var<workgroup> tile: array<u32, SORT_BLOCK>;

@compute @workgroup_size(SORT_BLOCK)
fn scan_blocks(@builtin(workgroup_id) wg: vec3<u32>, @builtin(local_invocation_index) t: u32) {
    let block = wg.x + wg.y * params.groups_x;
    let i = block * SORT_BLOCK + t;
    var own = 0u;
    if (i < params.len) {
        own = data[i];
    }
    tile[t] = own;
    workgroupBarrier();
    // Hillis-Steele inclusive scan.
    for (var offset = 1u; offset < SORT_BLOCK; offset = offset * 2u) {
        var add = 0u;
        if (t >= offset) {
            add = tile[t - offset];
        }
        workgroupBarrier();
        tile[t] = tile[t] + add;
        workgroupBarrier();
    }
    if (i < params.len) {
        data[i] = tile[t] - own;
    }
    if (t == SORT_BLOCK - 1u) {
        sums[block] = tile[SORT_BLOCK - 1u];
    }
}

@compute @workgroup_size(SORT_BLOCK)
fn add_sums(@builtin(workgroup_id) wg: vec3<u32>, @builtin(local_invocation_index) t: u32) {
    let block = wg.x + wg.y * params.groups_x;
    let i = block * SORT_BLOCK + t;
    if (i < params.len) {
        data[i] = data[i] + sums[block];
    }
}
