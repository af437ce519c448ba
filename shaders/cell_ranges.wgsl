// Cell start/end ranges from key-sorted cell keys, equal to iisph-core's CellRanges:
// particles start[k]..end[k] of the sorted order lie in cell k; empty cells have
// start == end == 0, and every key past the grid (INVALID_KEY and the solver's markers) ends the ranges.

struct RangeParams {
    n: u32,
    key_count: u32,
    groups_x: u32,
    _pad: u32,
}

@group(0) @binding(0) var<uniform> params: RangeParams;
@group(0) @binding(1) var<storage, read> sorted_keys: array<u32>;
@group(0) @binding(2) var<storage, read_write> cell_start: array<u32>;
@group(0) @binding(3) var<storage, read_write> cell_end: array<u32>;

@compute @workgroup_size(WORKGROUP_SIZE)
fn clear_ranges(@builtin(global_invocation_id) gid: vec3<u32>, @builtin(num_workgroups) groups: vec3<u32>) {
    let k = gid.x + gid.y * groups.x * WORKGROUP_SIZE;
    if (k < params.key_count) {
        cell_start[k] = 0u;
        cell_end[k] = 0u;
    }
}

@compute @workgroup_size(WORKGROUP_SIZE)
fn find_ranges(@builtin(global_invocation_id) gid: vec3<u32>, @builtin(num_workgroups) groups: vec3<u32>) {
    let i = gid.x + gid.y * groups.x * WORKGROUP_SIZE;
    if (i >= params.n) {
        return;
    }
    let key = sorted_keys[i];
    // The solver's markers past the grid (flying, drained, lost, unborn) have no cell: a
    // write at their key would land, clamped, in the last cell's range.
    if (key >= params.key_count) {
        return;
    }
    if (i == 0u || sorted_keys[i - 1u] != key) {
        cell_start[key] = i;
    }
    if (i + 1u == params.n || sorted_keys[i + 1u] != key) {
        cell_end[key] = i + 1u;
    }
}
