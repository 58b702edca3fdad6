// The tile-resident step of a grid piece (t1's `t1-tile` ablations): one
// workgroup loads a TILE x TILE tile of the piece with a halo of HALO cells
// into workgroup memory, runs its part of the step there, and writes only
// the tile back: a dispatch reads and writes x and v once (the halo's reads
// hit the cache), instead of once per stage and colour class.
//
// The head dispatch (HEAD) runs the forces (implicit grid springs: every
// spring of a kind has the same rest length and stiffness, so no link
// arrays), integration, image-space collision and response, then PASSES
// velocity-modification passes; a following dispatch runs PASSES more
// passes. The halo is what the work reaches (src/backends/wgpu_image/tile.rs, `halo`): the
// forces 2 cells (bend springs), each Gauss–Seidel velocity-modification
// pass 6 (its eight colour classes, each moving a vertex from one
// neighbour's state the classes before left). Halo cells are computed like
// the tile's, from values that are wrong near the halo's edge; those never
// reach the tile.
//
// The arithmetic is common.wgsl's, integrate.wgsl's and
// collision_image.wgsl's (`image_contact`); the constants TILE, HALO,
// SIDE, PER_THREAD, HEAD, PASSES, FIRST_CLASS, END_CLASS, STEPS and `tile_contact`
// are prepended by src/backends/wgpu_image/tile.rs for each configuration. Where the whole
// piece fits one workgroup (the `t1-block` ablation: one tile, halo 0),
// a dispatch runs STEPS whole steps.

struct TileGrid {
    // x grid size m along u, y n along v, z first vertex, w tiles along u
    dims: vec4<u32>,
    // rest lengths (m): x stretch, y shear, z bend
    rest: vec4<f32>,
    // stiffnesses (N/m): x stretch, y shear, z bend
    k: vec4<f32>,
    // x vertex mass (kg), y damping (N s/m), z 1 when stretch springs are limited, w 1 when shear springs are
    material: vec4<f32>,
}

@group(0) @binding(17) var<uniform> G: TileGrid;

const THREADS: u32 = 256u;

// The region: SIDE x SIDE cells, row-major; xyz and 1/m in w (a cell
// outside the piece holds -1 in w), velocity in v.
var<workgroup> wx: array<vec4<f32>, SIDE * SIDE>;
var<workgroup> wv: array<vec4<f32>, SIDE * SIDE>;

// Global grid coordinates of region cell c.
fn cell_uv(origin: vec2<i32>, c: u32) -> vec2<i32> {
    return origin + vec2<i32>(i32(c % u32(SIDE)), i32(c / u32(SIDE)));
}

fn in_piece(uv: vec2<i32>) -> bool {
    return uv.x >= 0 && uv.y >= 0 && uv.x < i32(G.dims.x) && uv.y < i32(G.dims.y);
}

fn vertex_of(uv: vec2<i32>) -> u32 {
    return G.dims.z + u32(uv.y) * G.dims.x + u32(uv.x);
}

// The region cell of global (u, v), or -1 outside the region or the piece.
fn cell_of(origin: vec2<i32>, uv: vec2<i32>) -> i32 {
    let r = uv - origin;
    if (!in_piece(uv) || r.x < 0 || r.y < 0 || r.x >= SIDE || r.y >= SIDE) {
        return -1;
    }
    return r.y * SIDE + r.x;
}

// The force on position x at grid (u, v) from its spring to the neighbour
// at offset d, of rest length `rest` and stiffness k (none where the
// neighbour is outside the piece or the region).
fn grid_spring(origin: vec2<i32>, uv: vec2<i32>, x: vec3<f32>, d: vec2<i32>, rest: f32, k: f32) -> vec3<f32> {
    let o = cell_of(origin, uv + d);
    if (o < 0) {
        return vec3<f32>(0.0);
    }
    return spring_force(x, wx[o].xyz, rest, k);
}

fn grid_force(origin: vec2<i32>, c: u32) -> vec3<f32> {
    let uv = cell_uv(origin, c);
    let x = wx[c].xyz;
    var f = P.gravity_dt.xyz * G.material.x - wv[c].xyz * G.material.y;
    let st = G.rest.x;
    let sh = G.rest.y;
    let be = G.rest.z;
    f += grid_spring(origin, uv, x, vec2<i32>(1, 0), st, G.k.x);
    f += grid_spring(origin, uv, x, vec2<i32>(-1, 0), st, G.k.x);
    f += grid_spring(origin, uv, x, vec2<i32>(0, 1), st, G.k.x);
    f += grid_spring(origin, uv, x, vec2<i32>(0, -1), st, G.k.x);
    f += grid_spring(origin, uv, x, vec2<i32>(1, 1), sh, G.k.y);
    f += grid_spring(origin, uv, x, vec2<i32>(-1, -1), sh, G.k.y);
    f += grid_spring(origin, uv, x, vec2<i32>(1, -1), sh, G.k.y);
    f += grid_spring(origin, uv, x, vec2<i32>(-1, 1), sh, G.k.y);
    f += grid_spring(origin, uv, x, vec2<i32>(2, 0), be, G.k.z);
    f += grid_spring(origin, uv, x, vec2<i32>(-2, 0), be, G.k.z);
    f += grid_spring(origin, uv, x, vec2<i32>(0, 2), be, G.k.z);
    f += grid_spring(origin, uv, x, vec2<i32>(0, -2), be, G.k.z);
    return f;
}

// Colour class `colour` (1..=8, as src/model.rs numbers them) of the grid's
// stretch and shear springs: whether cell (u, v) is the first end of its
// spring of the class, and the offset to the other end.
struct ClassSpring {
    leads: bool,
    offset: vec2<i32>,
    rest: f32,
}

fn class_spring(colour: u32, uv: vec2<i32>) -> ClassSpring {
    // Classes 1, 2: along u by the parity of u; 3, 4: along v by v's; 5, 6:
    // the diagonal (u, v)-(u+1, v+1) by u's; 7, 8: the anti-diagonal (u+1,
    // v)-(u, v+1), led by its (u, v+1) end, by u's.
    let odd_class = (colour % 2u) == 0u; // 2, 4, 6, 8: the odd parity
    var parity: i32;
    var offset: vec2<i32>;
    var limited: bool;
    var rest: f32;
    if (colour <= 4u) {
        rest = G.rest.x;
        limited = G.material.z == 1.0;
        if (colour <= 2u) {
            parity = uv.x;
            offset = vec2<i32>(1, 0);
        } else {
            parity = uv.y;
            offset = vec2<i32>(0, 1);
        }
    } else {
        rest = G.rest.y;
        limited = G.material.w == 1.0;
        parity = uv.x;
        if (colour <= 6u) {
            offset = vec2<i32>(1, 1);
        } else {
            offset = vec2<i32>(1, -1);
        }
    }
    let odd = (parity & 1) == 1;
    return ClassSpring(limited && odd == odd_class, offset, rest);
}

// One velocity-modification class on the region, in place: each pair's
// first end updates both ends from their values before the class (no two
// springs of a class share a vertex), as velocity_modification.wgsl's
// gather does for each end.
fn modify_class(origin: vec2<i32>, tid: u32, colour: u32, lag: f32, dt: f32) {
    for (var k = 0u; k < PER_THREAD; k++) {
        let c = tid + k * THREADS;
        if (c >= u32(SIDE * SIDE) || wx[c].w < 0.0) {
            continue;
        }
        let uv = cell_uv(origin, c);
        if (colour == 0u) {
            // A tether to a pin: the pin never moves, so its state in
            // device memory is its state now.
            let i = vertex_of(uv);
            let l = limit_links[i];
            if (l.other == i) {
                continue;
            }
            let xj = x_in[l.other];
            let vj = v_in[l.other].xyz;
            let vi = wv[c].xyz;
            let xi = wx[c];
            let dv = tether_modification(xi.xyz - vi * lag, xj.xyz - vj * lag, vi, vj, xi.w, xj.w, l.rest, P.coeffs.z, dt);
            wv[c] = vec4<f32>(vi + dv, 0.0);
            wx[c] = vec4<f32>(xi.xyz + dv * lag, xi.w);
            continue;
        }
        let s = class_spring(colour, uv);
        if (!s.leads) {
            continue;
        }
        let o = cell_of(origin, uv + s.offset);
        if (o < 0) {
            continue;
        }
        let xi = wx[c];
        let xj = wx[o];
        let vi = wv[c].xyz;
        let vj = wv[o].xyz;
        let si = xi.xyz - vi * lag;
        let sj = xj.xyz - vj * lag;
        let dvi = velocity_modification(si, sj, vi, vj, xi.w, xj.w, s.rest, P.coeffs.z, dt);
        let dvj = velocity_modification(sj, si, vj, vi, xj.w, xi.w, s.rest, P.coeffs.z, dt);
        wv[c] = vec4<f32>(vi + dvi, 0.0);
        wx[c] = vec4<f32>(xi.xyz + dvi * lag, xi.w);
        wv[o] = vec4<f32>(vj + dvj, 0.0);
        wx[o] = vec4<f32>(xj.xyz + dvj * lag, xj.w);
    }
}

@compute @workgroup_size(256)
fn main(@builtin(workgroup_id) wg: vec3<u32>, @builtin(local_invocation_index) tid: u32) {
    let tile = vec2<i32>(i32(wg.x), i32(wg.y));
    let origin = tile * TILE - vec2<i32>(HALO);
    let dt = P.gravity_dt.w;
    let forward_euler = P.counts.w == 1u;
    for (var k = 0u; k < PER_THREAD; k++) {
        let c = tid + k * THREADS;
        if (c < u32(SIDE * SIDE)) {
            let uv = cell_uv(origin, c);
            if (in_piece(uv)) {
                let i = vertex_of(uv);
                wx[c] = x_in[i];
                wv[c] = v_in[i];
            } else {
                wx[c] = vec4<f32>(0.0, 0.0, 0.0, -1.0);
                wv[c] = vec4<f32>(0.0);
            }
        }
    }
    workgroupBarrier();
    let lag = select(dt, 0.0, forward_euler);
    // STEPS > 1 only where the region is the whole piece (halo 0): a batch
    // of steps with the state in workgroup memory between them.
    for (var batch_step = 0u; batch_step < STEPS; batch_step++) {
    if (HEAD) {
        // TILE_OP(OP_KICK)
        // Forces read the neighbours' positions: every new velocity first, then the moves.
        var new_v: array<vec3<f32>, PER_THREAD>;
        for (var k = 0u; k < PER_THREAD; k++) {
            let c = tid + k * THREADS;
            if (c < u32(SIDE * SIDE) && wx[c].w >= 0.0) {
                new_v[k] = kicked_velocity(wv[c].xyz, grid_force(origin, c), wx[c].w, G.material.y);
            }
        }
        workgroupBarrier();
        // TILE_OP(OP_DRIFT)
        // TILE_OP(OP_COLLIDE) where maps
        for (var k = 0u; k < PER_THREAD; k++) {
            let c = tid + k * THREADS;
            if (c < u32(SIDE * SIDE) && wx[c].w >= 0.0) {
                var x = wx[c];
                if (forward_euler) {
                    x = vec4<f32>(x.xyz + wv[c].xyz * dt, x.w);
                }
                let v = vec4<f32>(new_v[k], 0.0);
                let moved = integrated_position(x, v.xyz);
                let contact = tile_contact(moved, v);
                wx[c] = contact.x;
                wv[c] = contact.v;
                let uv = cell_uv(origin, c);
                let r = uv - tile * TILE;
                if (r.x >= 0 && r.y >= 0 && r.x < TILE && r.y < TILE) {
                    let i = vertex_of(uv);
                    reported[i] = select(0u, 1u, contact.reported);
                    // A readback step on an adapter without timestamps runs fused too.
                    if (P.counts.z == 1u) {
                        pre[i] = vec4<f32>(moved.xyz, 0.0);
                    }
                }
            }
        }
        workgroupBarrier();
    }
    for (var p = 0u; p < PASSES; p++) {
        for (var colour = FIRST_CLASS; colour < END_CLASS; colour++) {
            // TILE_OP(OP_LIMIT_CLASS | colour << 8u)
            modify_class(origin, tid, colour, lag, dt);
            workgroupBarrier();
        }
    }
    }
    for (var k = 0u; k < PER_THREAD; k++) {
        let c = tid + k * THREADS;
        if (c < u32(SIDE * SIDE) && wx[c].w >= 0.0) {
            let uv = cell_uv(origin, c);
            let r = uv - tile * TILE;
            if (r.x >= 0 && r.y >= 0 && r.x < TILE && r.y < TILE) {
                let i = vertex_of(uv);
                x_out[i] = wx[c];
                v_out[i] = vec4<f32>(wv[c].xyz, 0.0);
            }
        }
    }
}
