// DRR line integrals, one invocation per ROI pixel, one dispatch per batch (z = request).
// Same semantics as src/drr/cpu.rs: the ray from the source through the pixel centre, in the
// bone sub-volume's voxel index space, clipped to the voxels' extent [-0.5, dims - 0.5] (slab
// method), cut into one-voxel slabs of its dominant axis with boundaries at half-integer index
// coordinates (Joseph's method, SamplePlan in mod.rs), each sampled at its midpoint, on a plane
// of voxel centres, the two clipped end slabs at their own midpoints; samples trilinear
// (position clamped to [0, dims - 1], i.e. edge voxels extended over the half-voxel border).
// The dominant coordinate of a whole slab's sample is set to its plane's integer index, so the
// trilinear sample is the bilinear one in that plane, as on the CPU.
// The volume is an r32float 3D texture read with textureLoad (r32float is not filterable
// without an optional feature, and a manual trilinear gives the same result on every adapter).

struct Request {
    origin: vec4<f32>,    // xyz: X-ray source in voxel index coordinates
    cam_a: vec4<f32>,     // xyz: camera-frame direction step per ROI column
    cam_b: vec4<f32>,     // xyz: camera-frame direction step per ROI row
    cam_0: vec4<f32>,     // xyz: camera-frame direction of ROI pixel (0, 0)
    to_index_x: vec4<f32>, // columns of camera frame -> voxel index direction matrix
    to_index_y: vec4<f32>,
    to_index_z: vec4<f32>,
    roi: vec4<u32>,       // ROI width, ROI height, offset of its first pixel in `out`, unused
}

struct Params {
    dims: vec4<u32>,      // xyz: volume size in voxels
}

@group(0) @binding(0) var volume: texture_3d<f32>;
@group(0) @binding(1) var<storage, read> requests: array<Request>;
@group(0) @binding(2) var<storage, read_write> out: array<f32>;
@group(0) @binding(3) var<uniform> params: Params;

fn lerp(a: f32, b: f32, t: f32) -> f32 {
    return a + t * (b - a);
}

fn load(c: vec3<i32>) -> f32 {
    return textureLoad(volume, c, 0).x;
}

fn sample(p_in: vec3<f32>, hi: vec3<f32>, cell_max: vec3<u32>) -> f32 {
    let p = clamp(p_in, vec3<f32>(0.0), hi);
    let cell = min(vec3<u32>(p), cell_max);
    let f = p - vec3<f32>(cell);
    let c = vec3<i32>(cell);
    let c00 = lerp(load(c), load(c + vec3<i32>(1, 0, 0)), f.x);
    let c10 = lerp(load(c + vec3<i32>(0, 1, 0)), load(c + vec3<i32>(1, 1, 0)), f.x);
    let c01 = lerp(load(c + vec3<i32>(0, 0, 1)), load(c + vec3<i32>(1, 0, 1)), f.x);
    let c11 = lerp(load(c + vec3<i32>(0, 1, 1)), load(c + vec3<i32>(1, 1, 1)), f.x);
    return lerp(lerp(c00, c10, f.y), lerp(c01, c11, f.y), f.z);
}

@compute @workgroup_size(8, 8, 1)
fn main(@builtin(global_invocation_id) gid: vec3<u32>) {
    let r = requests[gid.z];
    if (gid.x >= r.roi.x || gid.y >= r.roi.y) {
        return;
    }
    let cam = r.cam_a.xyz * f32(gid.x) + r.cam_b.xyz * f32(gid.y) + r.cam_0.xyz;
    let to_index = mat3x3<f32>(r.to_index_x.xyz, r.to_index_y.xyz, r.to_index_z.xyz);
    let dir = to_index * (cam / length(cam));
    let o = r.origin.xyz;
    let dims = vec3<f32>(params.dims.xyz);

    var t0 = 0.0;
    var t1 = 3.0e38;
    var hit = true;
    for (var a = 0; a < 3; a++) {
        let lo = -0.5;
        let hi = dims[a] - 0.5;
        if (abs(dir[a]) < 1e-12) {
            if (o[a] < lo || o[a] > hi) {
                hit = false;
            }
        } else {
            let inv = 1.0 / dir[a];
            let ta = (lo - o[a]) * inv;
            let tb = (hi - o[a]) * inv;
            t0 = max(t0, min(ta, tb));
            t1 = min(t1, max(ta, tb));
        }
    }
    var value = 0.0;
    if (hit && t1 > t0) {
        // The sample plan of SamplePlan::new in mod.rs.
        var axis = 0;
        if (abs(dir.y) > abs(dir[axis])) {
            axis = 1;
        }
        if (abs(dir.z) > abs(dir[axis])) {
            axis = 2;
        }
        let h = 1.0 / abs(dir[axis]);
        let phase = (0.5 - o[axis]) / dir[axis];
        let m0 = floor((t0 - phase) / h);
        let m1 = max(ceil((t1 - phase) / h), m0 + 1.0);
        let hi = dims - vec3<f32>(1.0);
        let cell_max = params.dims.xyz - vec3<u32>(2u);
        if (m1 - m0 <= 1.0) {
            value = sample(o + dir * (0.5 * (t0 + t1)), hi, cell_max) * (t1 - t0);
        } else {
            let b0 = phase + (m0 + 1.0) * h;
            let b1 = phase + (m1 - 1.0) * h;
            let start = o + dir * (b0 + 0.5 * h);
            let step = dir * h;
            let first_plane = round(start[axis]);
            let plane_step = sign(dir[axis]);
            let count = u32(m1 - m0 - 2.0);
            var sum = 0.0;
            for (var k = 0u; k < count; k++) {
                var p = start + step * f32(k);
                p[axis] = first_plane + plane_step * f32(k);
                sum += sample(p, hi, cell_max);
            }
            value = sample(o + dir * (0.5 * (t0 + b0)), hi, cell_max) * (b0 - t0)
                + sample(o + dir * (0.5 * (b1 + t1)), hi, cell_max) * (t1 - b1)
                + sum * h;
        }
    }
    out[r.roi.z + gid.y * r.roi.x + gid.x] = value;
}
