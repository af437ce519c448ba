// requires: billboard.wgsl
// The frame after a style's compute passes (water.wgsl's composite, spheres.wgsl's shade):
// their image drawn into a frame they could not write (a window's surface, another format),
// and the translucent walls over it, each fragment tested against the fluid's surface as
// well as the opaque scene's depth buffer (crates/iisph-gpu's render/frame.rs).

// The image the last compute pass composed (where it could not write the frame), and the
// depth buffer's value of the fluid's surface at each pixel (1: none).
@group(1) @binding(0) var composed: texture_2d<f32>;
@group(1) @binding(1) var<storage, read> surface_depth: array<f32>;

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

// A translucent wall's fragment, hidden where the fluid's surface is nearer.
@fragment
fn fs_glass(i: SolidOut) -> @location(0) vec4<f32> {
    let p = vec2<u32>(i.clip.xy);
    if i.clip.z >= surface_depth[p.y * textureDimensions(composed).x + p.x] {
        discard;
    }
    return solid_color(i);
}
