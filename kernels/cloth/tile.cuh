// The tile-resident step of a plain grid piece for the CUDA techniques
// (t2's `t2-tile` ablations), as shaders/wgpu_image/tile_step.wgsl is t1's: a block
// loads a tile of the piece with a halo into shared memory, runs its part of
// the step there (the head: forces on implicit grid springs, integration,
// image collision and response; then velocity-modification passes) and
// writes only the tile back. The plan (halo per dispatch, dispatches per
// step) is src/backends/gpu/tile.rs's.
//
// The dispatch is written once, `tile_dispatch`, over an `each` that runs a
// stage on every cell: on the device a block's threads, each its cells, then
// a barrier; on the CPU (kernels/host_check.cpp, the tests) every cell in
// turn. So the tests run the very sequence of stages the kernel runs.
#pragma once
#include "cloth.cuh"

// The ops a dispatch performs, in its order (the plan's codes, OP_*): the
// host build logs them, so a test holds the kernel's fixed order against
// the step plan (tests/cuda_tile.rs); nothing on the device.
#ifndef TILE_OP
#define TILE_OP(code) ((void)0)
#endif

#define TILE_THREADS 256
// Cells a thread holds a new velocity for between the forces and the moves:
// regions of up to 256 x 32 = 8192 cells (side 90).
#define TILE_CELLS_PER_THREAD 32

// src/backends/gpu/tile.rs's TileGrid (shaders/wgpu_image/tile_step.wgsl's).
struct TileGrid {
    unsigned m, n, first, tiles_u;  // grid size along u and v, first vertex
    float rest_stretch, rest_shear, rest_bend, rest_pad;  // m
    float k_stretch, k_shear, k_bend, k_pad;  // N/m
    float mass;           // kg, every vertex
    float damping;        // N s/m
    float limit_stretch;  // 1 when stretch springs are limited
    float limit_shear;    // 1 when shear springs are
};

// One dispatch of the plan (src/backends/gpu/tile.rs, TileDispatch).
struct TileDispatch {
    int tile;  // tile side, vertices (even)
    int halo;  // cells
    unsigned head;  // forces to collision first
    unsigned passes;
    unsigned first_class, end_class;  // a pass's classes (StepPlan::limit_classes)
    unsigned jacobi;  // 1: Jacobi passes (simulation.velocity_modification = "jacobi")
};

// A block's region: side x side cells, row-major, from grid (ou, ov); x
// holds 1/m in w, -1 for a cell outside the piece.
struct TileRegion {
    Vec4* x;
    Vec4* v;
    int ou, ov;  // region origin (grid coordinates)
    int tu, tv;  // tile origin
    int side;
    float inv_side;  // 1 / side: rows without an integer division
    int tile;
    TileGrid g;
};

CB_HD bool tile_in_piece(const TileGrid& g, int u, int v) { return u >= 0 && v >= 0 && u < (int)g.m && v < (int)g.n; }
CB_HD unsigned tile_vertex(const TileGrid& g, int u, int v) { return g.first + (unsigned)v * g.m + (unsigned)u; }
// Cell c's row in the region: c / side in float (the rounding error, under
// c / side * 2^-23, stays far below the 0.5 / side margin for regions of
// up to TILE_MAX_CELLS), where an integer division by a side known only at
// run time was much of the kernel's integer work.
CB_HD int tile_row(const TileRegion& r, int c) { return (int)(((float)c + 0.5f) * r.inv_side); }
CB_HD int tile_u(const TileRegion& r, int c) { return r.ou + c - tile_row(r, c) * r.side; }
CB_HD int tile_v(const TileRegion& r, int c) { return r.ov + tile_row(r, c); }

// The region cell of grid (u, v), or -1 outside the region or the piece.
CB_HD int tile_cell(const TileRegion& r, int u, int v) {
    int a = u - r.ou, b = v - r.ov;
    if (!tile_in_piece(r.g, u, v) || a < 0 || b < 0 || a >= r.side || b >= r.side) return -1;
    return b * r.side + a;
}

// Whether cell c is in the tile itself (written back) and in the piece.
CB_HD bool tile_owns(const TileRegion& r, int c) {
    int u = tile_u(r, c), v = tile_v(r, c);
    return tile_in_piece(r.g, u, v) && u >= r.tu && v >= r.tv && u < r.tu + r.tile && v < r.tv + r.tile;
}

CB_HD void tile_load(TileRegion& r, int c, const Vec4* x_in, const Vec4* v_in) {
    int u = tile_u(r, c), v = tile_v(r, c);
    if (tile_in_piece(r.g, u, v)) {
        unsigned i = tile_vertex(r.g, u, v);
        r.x[c] = x_in[i];
        r.v[c] = v_in[i];
    } else {
        r.x[c] = Vec4{0.f, 0.f, 0.f, -1.f};
        r.v[c] = Vec4{0.f, 0.f, 0.f, 0.f};
    }
}

// The cell at offset (du, dv) from cell c at grid (u, v), or -1 outside the
// piece or the region. `inner`: c is at least as far in from the region's
// edge as the offset reaches, so the neighbour is in the region and only
// the piece can end there (a cell outside the piece holds -1 in w).
CB_HD int tile_neighbour(const TileRegion& r, int c, int u, int v, int du, int dv, bool inner) {
    if (!inner) return tile_cell(r, u + du, v + dv);
    int o = c + dv * r.side + du;
    return r.x[o].w < 0.f ? -1 : o;
}

CB_HD Vec3 tile_spring(const TileRegion& r, int c, int u, int v, Vec3 x, int du, int dv, float rest, float k, bool inner) {
    int o = tile_neighbour(r, c, u, v, du, dv, inner);
    return o < 0 ? v3(0.f, 0.f, 0.f) : spring_force(x, xyz(r.x[o]), rest, k);
}

// Gravity, damping and the grid's springs: the velocity after the kick
// (force_velocity of cloth.cu without link arrays).
CB_HD Vec3 tile_force_velocity(const StepParams& P, const TileRegion& r, int c, bool inner) {
    int u = tile_u(r, c), v = tile_v(r, c);
    Vec3 x = xyz(r.x[c]);
    const TileGrid& g = r.g;
    Vec3 f = P.gravity * g.mass - xyz(r.v[c]) * g.damping;
    f = f + tile_spring(r, c, u, v, x, 1, 0, g.rest_stretch, g.k_stretch, inner);
    f = f + tile_spring(r, c, u, v, x, -1, 0, g.rest_stretch, g.k_stretch, inner);
    f = f + tile_spring(r, c, u, v, x, 0, 1, g.rest_stretch, g.k_stretch, inner);
    f = f + tile_spring(r, c, u, v, x, 0, -1, g.rest_stretch, g.k_stretch, inner);
    f = f + tile_spring(r, c, u, v, x, 1, 1, g.rest_shear, g.k_shear, inner);
    f = f + tile_spring(r, c, u, v, x, -1, -1, g.rest_shear, g.k_shear, inner);
    f = f + tile_spring(r, c, u, v, x, 1, -1, g.rest_shear, g.k_shear, inner);
    f = f + tile_spring(r, c, u, v, x, -1, 1, g.rest_shear, g.k_shear, inner);
    f = f + tile_spring(r, c, u, v, x, 2, 0, g.rest_bend, g.k_bend, inner);
    f = f + tile_spring(r, c, u, v, x, -2, 0, g.rest_bend, g.k_bend, inner);
    f = f + tile_spring(r, c, u, v, x, 0, 2, g.rest_bend, g.k_bend, inner);
    f = f + tile_spring(r, c, u, v, x, 0, -2, g.rest_bend, g.k_bend, inner);
    return kicked_velocity(xyz(r.v[c]), f, r.x[c].w, g.damping, P.kick, P.damping_theta);
}

// Cell c takes velocity new_v: forward Euler moves x with the old v, the
// others with the new; then image collision and response (maps: null for
// none). Whether it was reported.
CB_HD bool tile_move(const StepParams& P, const ImageMaps* maps, TileRegion& r, int c, Vec3 new_v) {
    Vec4 x = r.x[c];
    Vec3 moved_by = P.forward_euler ? xyz(r.v[c]) : new_v;
    x = with_w(xyz(x) + moved_by * P.dt, x.w);
    Vec4 v = with_w(new_v, 0.f);
    bool hit = maps != nullptr && image_collide(P, *maps, &x, &v);
    r.x[c] = x;
    r.v[c] = v;
    return hit;
}

// Colour class `colour` (src/model.rs's numbering) of the grid's stretch
// and shear springs at (u, v): whether (u, v) is its spring's first end, and
// the offset to the other (shaders/wgpu_image/tile_step.wgsl's class_spring).
CB_HD bool tile_class_spring(const TileGrid& g, unsigned colour, int u, int v, int* du, int* dv, float* rest) {
    bool odd_class = colour % 2u == 0u;
    int parity;
    bool limited;
    if (colour <= 4u) {
        *rest = g.rest_stretch;
        limited = g.limit_stretch == 1.f;
        parity = colour <= 2u ? u : v;
        *du = colour <= 2u ? 1 : 0;
        *dv = colour <= 2u ? 0 : 1;
    } else {
        *rest = g.rest_shear;
        limited = g.limit_shear == 1.f;
        parity = u;
        *du = 1;
        *dv = colour <= 6u ? 1 : -1;
    }
    return limited && ((parity & 1) == 1) == odd_class;
}

// Cell c's correction from its tether to a pin (class 0), from start
// positions si (m) and velocity vi (m/s); zero where it has none. The pin
// never moves, so its state in device memory is its state now.
CB_HD Vec3 tile_tether_correction(const StepParams& P, const TileRegion& r, int u, int v, Vec4 xi, Vec3 si, Vec3 vi, const LimitLink* limit_links,
                                  const Vec4* x_in, const Vec4* v_in, float lag) {
    unsigned i = tile_vertex(r.g, u, v);
    LimitLink l = limit_links[i];
    if (l.other == i) return v3(0.f, 0.f, 0.f);
    Vec4 xj = x_in[l.other];
    Vec3 vj = xyz(v_in[l.other]);
    return tether_modification(si, xyz(xj) - vj * lag, vi, vj, xi.w, xj.w, l.rest, P.tau, P.dt);
}

// One velocity-modification class at cell c, in place: a pair's first end
// moves both ends from their values before the class (modified() of
// cloth.cu, for each end); class 0 is the cell's tether to a pin, whose
// state in device memory is its state now (a pin never moves).
CB_HD void tile_modify(const StepParams& P, TileRegion& r, int c, unsigned colour, const LimitLink* limit_links, const Vec4* x_in, const Vec4* v_in) {
    if (r.x[c].w < 0.f) return;
    float lag = P.forward_euler ? 0.f : P.dt;
    int u = tile_u(r, c), v = tile_v(r, c);
    Vec4 xi = r.x[c];
    Vec3 vi = xyz(r.v[c]);
    if (colour == 0u) {
        Vec3 dv = tile_tether_correction(P, r, u, v, xi, xyz(xi) - vi * lag, vi, limit_links, x_in, v_in, lag);
        r.v[c] = with_w(vi + dv, 0.f);
        r.x[c] = with_w(xyz(xi) + dv * lag, xi.w);
        return;
    }
    int du, dv;
    float rest;
    if (!tile_class_spring(r.g, colour, u, v, &du, &dv, &rest)) return;
    int o = tile_cell(r, u + du, v + dv);
    if (o < 0) return;
    Vec4 xj = r.x[o];
    Vec3 vj = xyz(r.v[o]);
    Vec3 si = xyz(xi) - vi * lag, sj = xyz(xj) - vj * lag;
    Vec3 dvi = velocity_modification(si, sj, vi, vj, xi.w, xj.w, rest, P.tau, P.dt);
    Vec3 dvj = velocity_modification(sj, si, vj, vi, xj.w, xi.w, rest, P.tau, P.dt);
    r.v[c] = with_w(vi + dvi, 0.f);
    r.x[c] = with_w(xyz(xi) + dvi * lag, xi.w);
    r.v[o] = with_w(vj + dvj, 0.f);
    r.x[o] = with_w(xyz(xj) + dvj * lag, xj.w);
}

// The offset from grid (u, v) to the other end of its spring of colour
// class `colour` (1..=8), whichever end it is: the first end's offset as
// tile_class_spring gives it, negated at the second end.
CB_HD void tile_class_offset(unsigned colour, int u, int v, int* du, int* dv) {
    int along = colour <= 2u ? 0 : colour <= 4u ? 1 : colour <= 6u ? 2 : 3;  // u, v, diagonal, anti-diagonal
    bool odd = ((along == 1 ? v : u) & 1) == 1;
    int s = odd == (colour % 2u == 0u) ? 1 : -1;
    *du = along == 1 ? 0 : s;
    *dv = along == 0 ? 0 : along == 3 ? -s : s;
}

// Cell c's correction in one Jacobi pass, every spring read at the pass's
// start: jacobi_correction of cloth.cuh over the implicit grid's springs
// (class 0 the cell's tether, its pin read from device memory: a pin never
// moves), in the same class order.
CB_HD Vec3 tile_jacobi_correction(const StepParams& P, const TileRegion& r, int c, unsigned first_class, unsigned end_class, const LimitLink* limit_links,
                                  const Vec4* x_in, const Vec4* v_in, bool inner) {
    float lag = P.forward_euler ? 0.f : P.dt;
    int u = tile_u(r, c), v = tile_v(r, c);
    Vec4 xi = r.x[c];
    Vec3 vi = xyz(r.v[c]);
    Vec3 si = xyz(xi) - vi * lag;
    JacobiSum sum = jacobi_sum();
    for (unsigned colour = first_class; colour < end_class; ++colour) {
        if (colour == 0u) {
            jacobi_add(&sum, tile_tether_correction(P, r, u, v, xi, si, vi, limit_links, x_in, v_in, lag));
            continue;
        }
        bool stretch = colour <= 4u;
        if ((stretch ? r.g.limit_stretch : r.g.limit_shear) != 1.f) continue;
        int du, dv;
        tile_class_offset(colour, u, v, &du, &dv);
        int o = tile_neighbour(r, c, u, v, du, dv, inner);
        if (o < 0) continue;
        float rest = stretch ? r.g.rest_stretch : r.g.rest_shear;
        Vec4 xj = r.x[o];
        Vec3 vj = xyz(r.v[o]);
        jacobi_add(&sum, velocity_modification(si, xyz(xj) - vj * lag, vi, vj, xi.w, xj.w, rest, P.tau, P.dt));
    }
    return jacobi_mean(sum);
}

// One dispatch on a block's region: `each(inset, f)` calls f(cell, slot)
// for every cell at least `inset` cells in from the region's edge and
// returns when all are done (slot: where the cell's scratch lives, the same
// for the same inset). A stage skips the rings that can no longer reach the
// tile: after the head, cells within 2 of the edge hold wrong values (their
// forces missed neighbours outside), and each Jacobi pass spreads that by
// one cell, so pass p computes only from ring 2 + p + 1 in (never past the
// halo: the whole piece's region has none). Gauss-Seidel passes compute
// every cell.
template <class Each>
CB_HD void tile_dispatch(const StepParams& P, const ImageMaps* maps, TileRegion& r, const TileDispatch& D, const Vec4* x_in, const Vec4* v_in, Vec4* x_out,
                         Vec4* v_out, unsigned* reported, const LimitLink* limit_links, Vec3* scratch, Each each) {
    each(0, [&](int c, int) { tile_load(r, c, x_in, v_in); });
    int wrong = 0;  // rings in from the edge that hold wrong values
    if (D.head) {
        TILE_OP(OP_KICK);
        wrong = D.halo < 2 ? D.halo : 2;
        // The forces read neighbours' positions: every new velocity first, then the moves.
        each(wrong, [&](int c, int s) {
            if (r.x[c].w >= 0.f) scratch[s] = tile_force_velocity(P, r, c, wrong >= 2);
        });
        TILE_OP(OP_DRIFT);
        if (maps) TILE_OP(OP_COLLIDE);
        each(wrong, [&](int c, int s) {
            if (r.x[c].w < 0.f) return;
            bool hit = tile_move(P, maps, r, c, scratch[s]);
            if (tile_owns(r, c)) reported[tile_vertex(r.g, tile_u(r, c), tile_v(r, c))] = hit ? 1u : 0u;
        });
    }
    for (unsigned pass = 0; pass < D.passes; ++pass) {
        if (D.jacobi) {
            // Every correction from the pass's start, then every move.
            TILE_OP(OP_LIMIT_JACOBI);
            wrong = wrong + 1 < D.halo ? wrong + 1 : D.halo;
            // Stretch and shear springs reach one cell: `inner` from ring 1.
            each(wrong, [&](int c, int s) {
                if (r.x[c].w >= 0.f) scratch[s] = tile_jacobi_correction(P, r, c, D.first_class, D.end_class, limit_links, x_in, v_in, wrong >= 1);
            });
            float lag = P.forward_euler ? 0.f : P.dt;
            each(wrong, [&](int c, int s) {
                if (r.x[c].w < 0.f) return;
                r.v[c] = with_w(xyz(r.v[c]) + scratch[s], 0.f);
                r.x[c] = with_w(xyz(r.x[c]) + scratch[s] * lag, r.x[c].w);
            });
            continue;
        }
        for (unsigned colour = D.first_class; colour < D.end_class; ++colour) {
            TILE_OP(OP_LIMIT_CLASS | colour << 8u);
            each(0, [&](int c, int) { tile_modify(P, r, c, colour, limit_links, x_in, v_in); });
        }
    }
    each(0, [&](int c, int) {
        if (!tile_owns(r, c)) return;
        unsigned i = tile_vertex(r.g, tile_u(r, c), tile_v(r, c));
        x_out[i] = r.x[c];
        v_out[i] = with_w(xyz(r.v[c]), 0.f);
    });
}

// The region of tile (a, b) of dispatch D in cells x, v.
CB_HD TileRegion tile_region(const TileGrid& g, const TileDispatch& D, int a, int b, Vec4* x, Vec4* v) {
    TileRegion r;
    r.x = x;
    r.v = v;
    r.tu = a * D.tile;
    r.tv = b * D.tile;
    r.ou = r.tu - D.halo;
    r.ov = r.tv - D.halo;
    r.side = D.tile + 2 * D.halo;
    r.inv_side = 1.f / (float)r.side;
    r.tile = D.tile;
    r.g = g;
    return r;
}
