// Flat colour and 1:1 image copies inside egui's render pass (see flat.rs): one triangle that
// covers the viewport egui sets to the paint callback's rectangle.

struct VertexOut {
    @builtin(position) clip: vec4<f32>,
    // 0–1 across the viewport, top to bottom.
    @location(0) uv: vec2<f32>,
};

@vertex
fn vs_flat(@builtin(vertex_index) index: u32) -> VertexOut {
    let uv = vec2<f32>(f32((index << 1u) & 2u), f32(index & 2u));
    var out: VertexOut;
    out.clip = vec4<f32>(uv.x * 2.0 - 1.0, 1.0 - uv.y * 2.0, 0.0, 1.0);
    out.uv = uv;
    return out;
}

// The colour comes from the blend constant (source factor `Constant`, destination `Zero`).
@fragment
fn fs_fill() -> @location(0) vec4<f32> {
    return vec4<f32>(1.0);
}

@group(0) @binding(0) var image: texture_2d<f32>;

// The image texel under this pixel: the image has the viewport's size in pixels.
fn texel(uv: vec2<f32>) -> vec4<f32> {
    let size = textureDimensions(image);
    let at = min(vec2<u32>(uv * vec2<f32>(size)), size - vec2<u32>(1u, 1u));
    return textureLoad(image, at, 0);
}

// Into a gamma-space target (Rgba8Unorm, what egui prefers): the encoded bytes as they are.
@fragment
fn fs_copy_gamma(in: VertexOut) -> @location(0) vec4<f32> {
    return texel(in.uv);
}

// Into an sRGB target: decoded, as egui's own shader does for such targets.
@fragment
fn fs_copy_linear(in: VertexOut) -> @location(0) vec4<f32> {
    let c = texel(in.uv);
    let lower = c.rgb / vec3<f32>(12.92);
    let higher = pow((c.rgb + vec3<f32>(0.055)) / vec3<f32>(1.055), vec3<f32>(2.4));
    return vec4<f32>(select(higher, lower, c.rgb < vec3<f32>(0.04045)), c.a);
}
