// A whole step of a small cloth in one dispatch of one workgroup: forces,
// the velocity-modification passes, integration and image-space collision,
// with a storage barrier between them instead of a kernel launch (at 32x32 a
// launch costs more than its work). Compiled after forces.wgsl,
// velocity_modification.wgsl, integrate.wgsl and collision_image.wgsl, whose
// per-vertex functions it calls; scenes without seams only.
// Reads x_in, v_in; writes x_out, v_out (v_scratch between passes).
override WHOLE_STEP_THREADS: u32 = 256u;

@compute @workgroup_size(WHOLE_STEP_THREADS)
fn whole_step(@builtin(local_invocation_index) t: u32) {
    let n = P.counts.x;
    for (var i = t; i < n; i = i + WHOLE_STEP_THREADS) {
        v_out[i] = vec4<f32>(forced_velocity(i), 0.0);
    }
    storageBarrier();
    var src = V_OUT;
    for (var pass_index = 0u; pass_index < P.counts.w; pass_index = pass_index + 1u) {
        let dst = select(V_OUT, V_SCRATCH, src == V_OUT);
        for (var i = t; i < n; i = i + WHOLE_STEP_THREADS) {
            let v = vec4<f32>(modified_velocity(i, src), 0.0);
            if (dst == V_OUT) {
                v_out[i] = v;
            } else {
                v_scratch[i] = v;
            }
        }
        storageBarrier();
        src = dst;
    }
    for (var i = t; i < n; i = i + WHOLE_STEP_THREADS) {
        let v = vec4<f32>(velocity_at(src, i), 0.0);
        let c = collide_image(i, integrated_position(x_in[i], v.xyz), v);
        x_out[i] = c.x;
        v_out[i] = c.v;
    }
}
