// Depth and triangle-id rendering with the CPU rasteriser's projection (generator/src/raster.rs):
// u = fx X/Z + cx, v = fy Y/Z + cy, pixel centres at integer coordinates, camera frame in mm
// looking down +z, vertices snapped to 1/256 px, triangles with a vertex nearer than `near`
// dropped (not clipped).

struct Camera {
    fx: f32,
    fy: f32,
    cx: f32,
    cy: f32,
    width: f32,
    height: f32,
    near: f32,
    pad: f32,
}

@group(0) @binding(0) var<uniform> cam: Camera;
// Camera-frame vertices of every frame of the batch, xyz packed.
@group(0) @binding(1) var<storage, read> verts: array<f32>;
// Three vertex indices (into `verts`) per triangle, every frame of the batch after another.
@group(0) @binding(2) var<storage, read> indices: array<u32>;

struct VertexOut {
    @builtin(position) pos: vec4<f32>,
    // View-space z (mm), interpolated perspective-correctly: the plane's exact depth.
    @location(0) z: f32,
    // Index of the triangle within its frame.
    @location(1) @interpolate(flat) tri: u32,
}

fn vertex(i: u32) -> vec3<f32> {
    return vec3<f32>(verts[3u * i], verts[3u * i + 1u], verts[3u * i + 2u]);
}

// Non-indexed draw of 3 vertices per triangle; `first_instance` carries the frame's first
// triangle so the id written is frame-local.
@vertex
fn vs(@builtin(vertex_index) vi: u32, @builtin(instance_index) first_tri: u32) -> VertexOut {
    let t = vi / 3u;
    var out: VertexOut;
    out.tri = t - first_tri;
    let za = vertex(indices[3u * t]).z;
    let zb = vertex(indices[3u * t + 1u]).z;
    let zc = vertex(indices[3u * t + 2u]).z;
    if min(za, min(zb, zc)) < cam.near {
        // All three corners at one point outside the view: nothing is drawn.
        out.pos = vec4<f32>(-2.0, -2.0, 0.5, 1.0);
        return out;
    }
    let p = vertex(indices[vi]);
    let iz = 1.0 / p.z;
    let u = round((cam.fx * p.x * iz + cam.cx) * 256.0) / 256.0;
    let v = round((cam.fy * p.y * iz + cam.cy) * 256.0) / 256.0;
    // Framebuffer pixel centres sit at +0.5; NDC y points up.
    let nx = (u + 0.5) * 2.0 / cam.width - 1.0;
    let ny = 1.0 - (v + 0.5) * 2.0 / cam.height;
    // Reversed z: the depth buffer holds near / z, affine in screen space like the CPU's 1/z.
    out.pos = vec4<f32>(nx * p.z, ny * p.z, cam.near, p.z);
    out.z = p.z;
    return out;
}

struct FragmentOut {
    // View-space (planar) z in mm.
    @location(0) z: f32,
    @location(1) tri: u32,
}

@fragment
fn fs(in: VertexOut) -> FragmentOut {
    var out: FragmentOut;
    out.z = in.z;
    out.tri = in.tri;
    return out;
}
