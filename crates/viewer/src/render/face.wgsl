// Face shading for facetalk's viewer: a soft three-light portrait setup (warm key, cool fill,
// rim) over a sky/ground ambient, wrapped diffuse with a per-channel wrap that lets red light
// reach further past the terminator (a cheap stand-in for subsurface scattering in skin), GGX
// specular, and a filmic tone curve. Output is linear; the sRGB target encodes it.

struct View {
    view_proj: mat4x4<f32>,
    eye: vec4<f32>,
    key_dir: vec4<f32>,
    key_color: vec4<f32>,
    fill_dir: vec4<f32>,
    fill_color: vec4<f32>,
    rim_dir: vec4<f32>,
    rim_color: vec4<f32>,
    sky: vec4<f32>,
    ground: vec4<f32>,
    wire: vec4<f32>,
};

struct Surface {
    base_color: vec4<f32>,
    // xyz: diffuse wrap per colour channel; w: ambient and diffuse occlusion (inside the mouth).
    wrap: vec4<f32>,
    // xyz: occlusion / (1 + wrap), the wrapped diffuse term's scale per channel.
    diffuse_scale: vec4<f32>,
    // GGX with roughness r (a = r²) and Schlick-GGX k = (r + 1)² / 8, precomputed per material:
    // x: a² − 1; y: specular reflectance at normal incidence; z: specular occlusion · a² / (4π);
    // w: k.
    spec: vec4<f32>,
};

@group(0) @binding(0) var<uniform> view: View;
@group(1) @binding(0) var<uniform> surface: Surface;

struct VertexIn {
    @location(0) position: vec3<f32>,
    @location(1) normal: vec3<f32>,
    @location(2) color: vec4<f32>,
};

struct VertexOut {
    @builtin(position) clip: vec4<f32>,
    @location(0) world: vec3<f32>,
    @location(1) normal: vec3<f32>,
    @location(2) color: vec4<f32>,
};

@vertex
fn vs_face(in: VertexIn) -> VertexOut {
    var out: VertexOut;
    out.clip = view.view_proj * vec4<f32>(in.position, 1.0);
    out.world = in.position;
    out.normal = in.normal;
    out.color = in.color;
    return out;
}

// The light directions are unit vectors and the colours carry the intensities (set on the CPU),
// and the material terms are precomputed (`Surface`): the fragment stage does only the
// per-pixel part of the same formulas.

// Wrapped diffuse: max((n·l + wrap) / (1 + wrap), 0) · occlusion per channel.
fn diffuse(n_dot_l: f32) -> vec3<f32> {
    return max(vec3<f32>(n_dot_l) + surface.wrap.xyz, vec3<f32>(0.0)) * surface.diffuse_scale.xyz;
}

// GGX D · Smith-Schlick G · Schlick F / (4 n·v), times the specular occlusion; `view_term` is
// the part that depends on the view only, occlusion · a² / (4π) / (n·v (1 − k) + k) (the n·v of
// G cancels the one of the denominator).
fn specular(n: vec3<f32>, v: vec3<f32>, l: vec3<f32>, n_dot_l: f32, view_term: f32) -> f32 {
    let h = normalize(v + l);
    let n_dot_h = max(dot(n, h), 0.0);
    let m = 1.0 - max(dot(v, h), 0.0);
    let m2 = m * m;
    let f0 = surface.spec.y;
    let f = f0 + (1.0 - f0) * (m2 * m2 * m);
    let q = n_dot_h * n_dot_h * surface.spec.x + 1.0;
    let k = surface.spec.w;
    return view_term * f * n_dot_l / (q * q * (n_dot_l * (1.0 - k) + k));
}

fn light(n: vec3<f32>, v: vec3<f32>, albedo: vec3<f32>, view_term: f32, dir: vec4<f32>, color: vec4<f32>) -> vec3<f32> {
    let l = dir.xyz;
    let cosine = dot(n, l);
    let spec = specular(n, v, l, max(cosine, 0.0), view_term);
    return color.rgb * (albedo * diffuse(cosine) + vec3<f32>(spec));
}

fn filmic(x: vec3<f32>) -> vec3<f32> {
    // Narkowicz's fit of the ACES curve.
    return clamp((x * (2.51 * x + 0.03)) / (x * (2.43 * x + 0.59) + 0.14), vec3<f32>(0.0), vec3<f32>(1.0));
}

@fragment
fn fs_face(in: VertexOut, @builtin(front_facing) front: bool) -> @location(0) vec4<f32> {
    var n = normalize(in.normal);
    if !front {
        n = -n;
    }
    let v = normalize(view.eye.xyz - in.world);
    let albedo = surface.base_color.rgb * in.color.rgb;
    let hemisphere = mix(view.ground.rgb, view.sky.rgb, 0.5 + 0.5 * n.y);
    let k = surface.spec.w;
    let view_term = surface.spec.z / (max(dot(n, v), 1e-3) * (1.0 - k) + k);
    var color = albedo * hemisphere * surface.wrap.w;
    color += light(n, v, albedo, view_term, view.key_dir, view.key_color);
    color += light(n, v, albedo, view_term, view.fill_dir, view.fill_color);
    color += light(n, v, albedo, view_term, view.rim_dir, view.rim_color);
    return vec4<f32>(filmic(color), 1.0);
}

struct WireIn {
    @location(0) position: vec3<f32>,
};

@vertex
fn vs_wire(in: WireIn) -> @builtin(position) vec4<f32> {
    // Half a millimetre towards the camera, so the lines win the depth test over their own faces.
    let lifted = in.position + normalize(view.eye.xyz - in.position) * 0.0005;
    return view.view_proj * vec4<f32>(lifted, 1.0);
}

@fragment
fn fs_wire() -> @location(0) vec4<f32> {
    return view.wire;
}
