// One colour class of a Gauss–Seidel velocity-modification pass against
// super-elasticity (velocity_modification_pass in src/backends/cpu): no two
// constraints of a class move the same vertex, so every vertex gathers its
// one constraint of the class (a link to itself when it has none) from what
// the classes before left. Class 0 holds the tethers to pins. COLOUR is set
// per pipeline.
//
// It runs on the end-of-step state after the collision response: with
// symplectic Euler and leapfrog x = x_start + v dt, so it predicts from
// x - v dt and moves x with each velocity change; forward Euler
// (counts.w = 1) moved x with the old v, so it predicts from x and leaves it.
override COLOUR: u32 = 0u;

// Vertex i's correction by its link of colour class c from x_in, v_in
// (class 0: its tether). `lag`: dt, or 0 for forward Euler.
fn limit_correction(i: u32, c: u32, lag: f32) -> vec3<f32> {
    let l = limit_links[c * P.counts.x + i];
    let dt = P.gravity_dt.w;
    let xi = x_in[i];
    let xj = x_in[l.other];
    let vi = v_in[i].xyz;
    let vj = v_in[l.other].xyz;
    let si = xi.xyz - vi * lag;
    let sj = xj.xyz - vj * lag;
    if (c == 0u) {
        return tether_modification(si, sj, vi, vj, xi.w, xj.w, l.rest, P.coeffs.z, dt);
    }
    return velocity_modification(si, sj, vi, vj, xi.w, xj.w, l.rest, P.coeffs.z, dt);
}

// The vertex moved by dv: its velocity, and its position by dv lag.
fn write_corrected(i: u32, dv: vec3<f32>, lag: f32) {
    v_out[i] = vec4<f32>(v_in[i].xyz + dv, 0.0);
    x_out[i] = vec4<f32>(x_in[i].xyz + dv * lag, x_in[i].w);
}

fn step_lag() -> f32 {
    return select(P.gravity_dt.w, 0.0, P.counts.w == 1u);
}

@compute @workgroup_size(64)
fn main(@builtin(global_invocation_id) gid: vec3<u32>, @builtin(num_workgroups) groups: vec3<u32>) {
    let i = vertex_index(gid, groups);
    if (i >= P.counts.x) {
        return;
    }
    let lag = step_lag();
    write_corrected(i, limit_correction(i, COLOUR, lag), lag);
}

// One Jacobi pass (velocity_modification_jacobi in src/backends/cpu; jacobi_correction
// in kernels/cloth/cloth.cuh): every vertex reads all its limited springs at
// the pass's start, one a colour class (class 0 its tether, a self-link where
// it has none), and takes the mean of the nonzero corrections. CLASSES is
// set per pipeline.
override CLASSES: u32 = 1u;

@compute @workgroup_size(64)
fn jacobi(@builtin(global_invocation_id) gid: vec3<u32>, @builtin(num_workgroups) groups: vec3<u32>) {
    let i = vertex_index(gid, groups);
    if (i >= P.counts.x) {
        return;
    }
    let lag = step_lag();
    var sum = vec3<f32>(0.0);
    var count = 0u;
    for (var c = 0u; c < CLASSES; c++) {
        let dv = limit_correction(i, c, lag);
        if (any(dv != vec3<f32>(0.0))) {
            sum += dv;
            count += 1u;
        }
    }
    write_corrected(i, select(sum, sum * (1.0 / f32(count)), count > 0u), lag);
}
