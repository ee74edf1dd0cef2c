// DRR line integrals, one invocation per ROI pixel, one dispatch per batch (z = request).
// Same semantics as src/drr/cpu.rs: the ray from the source through the pixel centre, in the
// bone sub-volume's voxel index space, clipped to the voxels' extent [-0.5, dims - 0.5] (slab
// method), cut into one-voxel slabs of its dominant axis with boundaries at half-integer index
// coordinates (Joseph's method, SamplePlan in mod.rs), each sampled at its midpoint, on a plane
// of voxel centres, the two clipped end slabs at their own midpoints; samples trilinear
// (position clamped to [0, dims - 1], i.e. edge voxels extended over the half-voxel border).
// The dominant coordinate of a whole slab's sample is set to its plane's integer index, and the
// sample is the bilinear one in that plane (four loads), as on the CPU. Samples outside the box
// of the occupied bricks (`Params::lo`, `hi`), which are exactly zero, are not taken: the ray
// is clipped to that box too, and only the slabs within one of it are sampled.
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
    lo: vec4<f32>,        // xyz: lower corner of the occupied box (voxel index coordinates)
    hi: vec4<f32>,        // xyz: upper corner (below lo where nothing is occupied)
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

// The bilinear sample on the voxel plane through p (p[axis] a whole number) whose in-plane
// axes step by eu and ev, clamped to the edge voxels like sample().
fn sample_plane(p_in: vec3<f32>, axis: i32, eu: vec3<i32>, ev: vec3<i32>, hi: vec3<f32>,
                cell_max: vec3<u32>) -> f32 {
    let p = clamp(p_in, vec3<f32>(0.0), hi);
    var c = vec3<i32>(min(vec3<u32>(p), cell_max));
    c[axis] = i32(p[axis]);
    let f = p - vec3<f32>(c);
    let fu = dot(f, vec3<f32>(eu));
    let fv = dot(f, vec3<f32>(ev));
    let low = lerp(load(c), load(c + eu), fu);
    let high = lerp(load(c + ev), load(c + eu + ev), fu);
    return lerp(low, high, fv);
}

// The part (t0, t1) of the ray o + t dir, t >= 0, inside the box [lo, hi] (slab method);
// t0 > t1 where it misses.
fn clip(o: vec3<f32>, dir: vec3<f32>, lo: vec3<f32>, hi: vec3<f32>) -> vec2<f32> {
    var t0 = 0.0;
    var t1 = 3.0e38;
    for (var a = 0; a < 3; a++) {
        if (abs(dir[a]) < 1e-12) {
            if (o[a] < lo[a] || o[a] > hi[a]) {
                return vec2<f32>(1.0, 0.0);
            }
        } else {
            let inv = 1.0 / dir[a];
            let ta = (lo[a] - o[a]) * inv;
            let tb = (hi[a] - o[a]) * inv;
            t0 = max(t0, min(ta, tb));
            t1 = min(t1, max(ta, tb));
        }
    }
    return vec2<f32>(t0, t1);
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

    let whole = clip(o, dir, vec3<f32>(-0.5), dims - vec3<f32>(0.5));
    let occupied = clip(o, dir, params.lo.xyz, params.hi.xyz);
    let t0 = whole.x;
    let t1 = whole.y;
    let hit = t1 > t0 && occupied.y > occupied.x;
    var value = 0.0;
    if (hit) {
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
            // The in-plane axes, in the order of the CPU's planes (u the faster).
            var eu = vec3<i32>(1, 0, 0);
            var ev = vec3<i32>(0, 0, 1);
            if (axis == 0) {
                eu = vec3<i32>(0, 1, 0);
            } else if (axis == 2) {
                ev = vec3<i32>(0, 1, 0);
            }
            // Sample k lies at t = b0 + (k + 0.5) h: those more than a slab outside the
            // occupied part of the ray are zero.
            let first = u32(max(floor((occupied.x - b0) / h - 1.5), 0.0));
            let end = u32(clamp(ceil((occupied.y - b0) / h + 0.5), 0.0, f32(count)));
            var sum = 0.0;
            for (var k = first; k < end; k++) {
                var p = start + step * f32(k);
                p[axis] = first_plane + plane_step * f32(k);
                sum += sample_plane(p, axis, eu, ev, hi, cell_max);
            }
            value = sample(o + dir * (0.5 * (t0 + b0)), hi, cell_max) * (b0 - t0)
                + sample(o + dir * (0.5 * (b1 + t1)), hi, cell_max) * (t1 - b1)
                + sum * h;
        }
    }
    out[r.roi.z + gid.y * r.roi.x + gid.x] = value;
}
