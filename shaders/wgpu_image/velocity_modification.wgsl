// One colour class of a Gauss–Seidel velocity-modification pass against
// super-elasticity (velocity_modification_pass in src/cpu): no two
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

@compute @workgroup_size(64)
fn main(@builtin(global_invocation_id) gid: vec3<u32>, @builtin(num_workgroups) groups: vec3<u32>) {
    let i = vertex_index(gid, groups);
    if (i >= P.counts.x) {
        return;
    }
    let l = limit_links[COLOUR * P.counts.x + i];
    let dt = P.gravity_dt.w;
    let lag = select(dt, 0.0, P.counts.w == 1u);
    let xi = x_in[i];
    let xj = x_in[l.other];
    let vi = v_in[i].xyz;
    let vj = v_in[l.other].xyz;
    let si = xi.xyz - vi * lag;
    let sj = xj.xyz - vj * lag;
    var dv: vec3<f32>;
    if (COLOUR == 0u) {
        dv = tether_modification(si, sj, vi, vj, xi.w, xj.w, l.rest, P.coeffs.z, dt);
    } else {
        dv = velocity_modification(si, sj, vi, vj, xi.w, xj.w, l.rest, P.coeffs.z, dt);
    }
    v_out[i] = vec4<f32>(vi + dv, 0.0);
    x_out[i] = vec4<f32>(xi.xyz + dv * lag, xi.w);
}

// One Jacobi pass (velocity_modification_jacobi in src/cpu; jacobi_correction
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
    let dt = P.gravity_dt.w;
    let lag = select(dt, 0.0, P.counts.w == 1u);
    let xi = x_in[i];
    let vi = v_in[i].xyz;
    let si = xi.xyz - vi * lag;
    var sum = vec3<f32>(0.0);
    var count = 0u;
    for (var c = 0u; c < CLASSES; c++) {
        let l = limit_links[c * P.counts.x + i];
        let xj = x_in[l.other];
        let vj = v_in[l.other].xyz;
        let sj = xj.xyz - vj * lag;
        var dv: vec3<f32>;
        if (c == 0u) {
            dv = tether_modification(si, sj, vi, vj, xi.w, xj.w, l.rest, P.coeffs.z, dt);
        } else {
            dv = velocity_modification(si, sj, vi, vj, xi.w, xj.w, l.rest, P.coeffs.z, dt);
        }
        if (any(dv != vec3<f32>(0.0))) {
            sum += dv;
            count += 1u;
        }
    }
    let dv = select(sum, sum * (1.0 / f32(count)), count > 0u);
    v_out[i] = vec4<f32>(vi + dv, 0.0);
    x_out[i] = vec4<f32>(xi.xyz + dv * lag, xi.w);
}
