// requires: billboard.wgsl
// The water style's frame after its compute passes (water.wgsl, step 4): the composed image
// drawn into a frame it cannot be copied into (a window's surface, another format), and the
// translucent walls over it, each fragment tested against the water's surface as well as
// the opaque scene's depth buffer.

@group(1) @binding(0) var<uniform> water: Water;
// water.wgsl's composed frame and the depth buffer's value of the water's surface at each
// pixel (1: none).
@group(1) @binding(1) var composed: texture_2d<f32>;
@group(1) @binding(2) var<storage, read> surface_depth: array<f32>;

// A triangle covering the screen.
@vertex
fn vs_screen(@builtin(vertex_index) i: u32) -> @builtin(position) vec4<f32> {
    let uv = vec2<f32>(f32((i << 1u) & 2u), f32(i & 2u));
    return vec4<f32>(uv * 2.0 - 1.0, 0.0, 1.0);
}

@fragment
fn fs_blit(@builtin(position) pos: vec4<f32>) -> @location(0) vec4<f32> {
    return textureLoad(composed, vec2<u32>(pos.xy), 0);
}

// A translucent wall's fragment, hidden where the water's surface is nearer.
@fragment
fn fs_glass(i: SolidOut) -> @location(0) vec4<f32> {
    let p = vec2<u32>(i.clip.xy);
    if i.clip.z >= surface_depth[p.y * u32(water.screen.z) + p.x] {
        discard;
    }
    return solid_color(i);
}
