// Scene shader of dpl-sim: Lambert + ambient from one directional light, a PCF shadow map,
// and procedural patterns in the object frame.

struct Globals {
    view_proj: mat4x4<f32>,
    light_view_proj: mat4x4<f32>,
    // xyz: direction the light travels (normalised); w: ambient
    light_dir: vec4<f32>,
    // x: 1 / shadow map size; y: depth bias; z: the tile's layer of the shadow maps
    shadow: vec4<f32>,
};

@group(0) @binding(0) var<uniform> globals: Globals;
@group(0) @binding(1) var shadow_maps: texture_depth_2d_array;
@group(0) @binding(2) var shadow_sampler: sampler_comparison;

// One drawn object: its pose, colour and pattern. Vertices carry the index of their object
// within the current batch, so a whole batch is one draw call.
struct Object {
    model: mat4x4<f32>,
    color: vec4<f32>,
    // x: pattern (0 solid, 1 checker, 2 stripes); y: size (m); z: contrast
    pattern: vec4<f32>,
};

const BATCH: u32 = 128u;

struct Objects {
    items: array<Object, BATCH>,
};

@group(1) @binding(0) var<uniform> objects: Objects;

struct VertexIn {
    @location(0) position: vec3<f32>,
    @location(1) normal: vec3<f32>,
    @location(2) object: u32,
};

struct VertexOut {
    @builtin(position) clip: vec4<f32>,
    @location(0) normal: vec3<f32>,
    @location(1) local: vec3<f32>,
    @location(2) light_clip: vec4<f32>,
    @location(3) color: vec4<f32>,
    @location(4) pattern: vec4<f32>,
};

@vertex
fn vs_main(v: VertexIn) -> VertexOut {
    let o = objects.items[v.object];
    let world = o.model * vec4<f32>(v.position, 1.0);
    var out: VertexOut;
    out.clip = globals.view_proj * world;
    out.normal = (o.model * vec4<f32>(v.normal, 0.0)).xyz;
    out.local = v.position;
    out.light_clip = globals.light_view_proj * world;
    out.color = o.color;
    out.pattern = o.pattern;
    return out;
}

@vertex
fn vs_shadow(v: VertexIn) -> @builtin(position) vec4<f32> {
    let o = objects.items[v.object];
    return globals.light_view_proj * o.model * vec4<f32>(v.position, 1.0);
}

fn lit_fraction(light_clip: vec4<f32>) -> f32 {
    let ndc = light_clip.xyz / light_clip.w;
    let uv = vec2<f32>(ndc.x * 0.5 + 0.5, 0.5 - ndc.y * 0.5);
    if (uv.x < 0.0 || uv.x > 1.0 || uv.y < 0.0 || uv.y > 1.0 || ndc.z > 1.0) {
        return 1.0;
    }
    let depth = ndc.z - globals.shadow.y;
    let texel = globals.shadow.x;
    let layer = i32(globals.shadow.z);
    var sum = 0.0;
    for (var dy = -1; dy <= 1; dy = dy + 1) {
        for (var dx = -1; dx <= 1; dx = dx + 1) {
            let offset = vec2<f32>(f32(dx), f32(dy)) * texel;
            sum = sum + textureSampleCompareLevel(shadow_maps, shadow_sampler, uv + offset, layer, depth);
        }
    }
    return sum / 9.0;
}

@fragment
fn fs_main(f: VertexOut) -> @location(0) vec4<f32> {
    var albedo = f.color.rgb;
    let kind = f.pattern.x;
    let size = max(f.pattern.y, 1e-4);
    if (kind > 0.5 && kind < 1.5) {
        let c = floor(f.local / size);
        let parity = (i32(c.x) + i32(c.y) + i32(c.z)) & 1;
        if (parity == 1) {
            albedo = albedo * (1.0 - f.pattern.z);
        }
    } else if (kind > 1.5) {
        let s = floor(f.local.x / size);
        if ((i32(s) & 1) == 1) {
            albedo = albedo * (1.0 - f.pattern.z);
        }
    }
    let n = normalize(f.normal);
    let to_light = -globals.light_dir.xyz;
    let diffuse = max(dot(n, to_light), 0.0);
    var lit = 1.0;
    if (diffuse > 0.0) {
        lit = lit_fraction(f.light_clip);
    }
    let ambient = globals.light_dir.w;
    let shade = ambient + (1.0 - ambient) * diffuse * lit;
    return vec4<f32>(albedo * shade, 1.0);
}
