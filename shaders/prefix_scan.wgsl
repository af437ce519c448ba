// Exclusive prefix sum of u32, in blocks of 256 (see crates/iisph-gpu/src/sort.rs):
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

var<workgroup> tile: array<u32, 256>;

@compute @workgroup_size(256)
fn scan_blocks(@builtin(workgroup_id) wg: vec3<u32>, @builtin(local_invocation_index) t: u32) {
    let block = wg.x + wg.y * params.groups_x;
    let i = block * 256u + t;
    var own = 0u;
    if (i < params.len) {
        own = data[i];
    }
    tile[t] = own;
    workgroupBarrier();
    // Hillis-Steele inclusive scan.
    for (var offset = 1u; offset < 256u; offset = offset * 2u) {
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
    if (t == 255u) {
        sums[block] = tile[255];
    }
}

@compute @workgroup_size(256)
fn add_sums(@builtin(workgroup_id) wg: vec3<u32>, @builtin(local_invocation_index) t: u32) {
    let block = wg.x + wg.y * params.groups_x;
    let i = block * 256u + t;
    if (i < params.len) {
        data[i] = data[i] + sums[block];
    }
}
