// cloth.cuh compiled for the CPU (build.rs, the `cc` crate), behind a C ABI,
// so tests/cuda_arithmetic.rs can compare the very arithmetic the CUDA
// kernels run with the Rust reference.
#include "cloth.cuh"
#include "skin.cuh"

#include <cstddef>

static Vec3 load(const float* p) { return v3(p[0], p[1], p[2]); }
static void store(Vec3 v, float* out) {
    out[0] = v.x;
    out[1] = v.y;
    out[2] = v.z;
}

extern "C" {
// One body vertex skinned as bvh.cu's skin_body does.
void cb_skin_vertex(const float* rest, const unsigned* influences, const float* joints, float* out) { skin_vertex(rest, influences, joints, out); }

// Sizes of the structs the host fills, for tests to compare with Rust's.
void cb_layout_sizes(unsigned* out) {
    out[0] = sizeof(StepParams);
    out[1] = sizeof(MapParams);
    out[2] = sizeof(VertexParams);
    out[3] = sizeof(Link);
    out[4] = sizeof(LimitLink);
    out[5] = offsetof(StepParams, n);
    out[6] = offsetof(MapParams, box_max);
    out[7] = offsetof(MapParams, front_velocity);
}

void cb_spring_force(const float* xi, const float* xj, float rest, float k, float* out) { store(spring_force(load(xi), load(xj), rest, k), out); }

void cb_velocity_modification(const float* xi, const float* xj, const float* vi, const float* vj, float wi, float wj, float rest, float tau, float dt,
                              int tether, float* out) {
    Vec3 r = tether ? tether_modification(load(xi), load(xj), load(vi), load(vj), wi, wj, rest, tau, dt)
                    : velocity_modification(load(xi), load(xj), load(vi), load(vj), wi, wj, rest, tau, dt);
    store(r, out);
}

// Vertex i's correction in one Jacobi pass (jacobi_correction), on Vec4
// positions and velocities and the GPU layout's limit links.
void cb_jacobi_correction(const float* x, const float* v, const void* limit_links, unsigned n, unsigned classes, unsigned i, float tau, float dt, float lag,
                          float* out) {
    store(jacobi_correction((const Vec4*)x, (const Vec4*)v, (const LimitLink*)limit_links, n, classes, i, tau, dt, lag), out);
}

void cb_bounded_seam_force(const float* f, const float* v, float inv_mass, float kick, float closing_speed, float* out) {
    store(bounded_seam_force(load(f), load(v), inv_mass, kick, closing_speed), out);
}

void cb_hold_force(const float* x, const float* v, const float* axis, float at, float mass, float rate, float* out) {
    store(hold_force(load(x), load(v), load(axis), at, mass, rate), out);
}

void cb_collision_response(const float* v, const float* n, float mu, float resilience, float* out) {
    store(collision_response(load(v), load(n), mu, resilience), out);
}

// Vertex i's seam arithmetic on positions x (Vec4s), the GPU layout's
// params and per-vertex closed flags: its open-seam force, its closed
// value, and whether it closes (1).
int cb_seam(const float* x, const void* vp, const unsigned* seam_closed, unsigned i, float* force, float* value) {
    const Vec4* xs = (const Vec4*)x;
    const VertexParams* p = (const VertexParams*)vp;
    store(seam_force(xs, p, i), force);
    store(seam_value(xs, p, i), value);
    return seam_within_tolerance(xs, p, seam_closed, i) ? 1 : 0;
}

// 1 and the normal, target and surface velocity when the point is inside
// the maps' body (velocity planes: 4 floats a texel, or null at rest).
int cb_image_contact(const float* front_depth, const float* back_depth, const unsigned char* front_normal, const unsigned char* back_normal,
                     const float* front_velocity, const float* back_velocity, unsigned resolution, unsigned view_axis, const float* box_min,
                     const float* box_max, const float* p, float offset, float band, float* normal, float* target, float* surface_velocity) {
    ImageMaps m = {front_depth, back_depth, front_normal, back_normal, resolution, view_axis, load(box_min), load(box_max), front_velocity, back_velocity};
    ImageContact c = image_contact(m, load(p), offset, band);
    store(c.normal, normal);
    store(c.target, target);
    store(c.surface_velocity, surface_velocity);
    return c.hit ? 1 : 0;
}
}

// ---- kernels/cloth/tile.cuh on the CPU: a dispatch's tiles one after another,
// each stage over every cell of the region in turn ----
#include <vector>

// The ops of the first tile of each dispatch, in order (TILE_OP), per
// thread: the tests run side by side.
static thread_local std::vector<unsigned> tile_op_log;
static thread_local bool tile_op_logging = false;
#define TILE_OP(code) (tile_op_logging ? tile_op_log.push_back(code) : (void)0)
#include "tile.cuh"

extern "C" {
void cb_tile_layout_sizes(unsigned* out) {
    out[0] = sizeof(TileGrid);
    out[1] = sizeof(TileDispatch);
}

// One dispatch of the tile-resident step over tiles_u x tiles_v tiles,
// (x_in, v_in) -> (x_out, v_out), as the device runs it (the maps: null
// pointers and has_maps 0 for none).
void cb_tile_dispatch(const StepParams* P, const MapParams* M, const float* front_depth, const float* back_depth, const unsigned char* front_normal,
                      const unsigned char* back_normal, unsigned has_maps, const float* x_in, const float* v_in, float* x_out, float* v_out,
                      unsigned* reported, const LimitLink* limit_links, const TileGrid* G, const TileDispatch* D, unsigned tiles_u, unsigned tiles_v) {
    const int side = D->tile + 2 * D->halo, cells = side * side;
    std::vector<Vec4> x(cells), v(cells);
    std::vector<Vec3> scratch(cells);
    ImageMaps maps = {front_depth, back_depth, front_normal, back_normal, M->resolution, M->view_axis, M->box_min, M->box_max, M->front_velocity, M->back_velocity};
    for (unsigned b = 0; b < tiles_v; ++b) {
        for (unsigned a = 0; a < tiles_u; ++a) {
            TileRegion r = tile_region(*G, *D, (int)a, (int)b, x.data(), v.data());
            tile_op_logging = a == 0 && b == 0;
            tile_dispatch(*P, has_maps ? &maps : nullptr, r, *D, (const Vec4*)x_in, (const Vec4*)v_in, (Vec4*)x_out, (Vec4*)v_out, reported, limit_links,
                          scratch.data(), [&](int inset, auto stage) {
                              for (int b = inset; b < side - inset; ++b)
                                  for (int a = inset; a < side - inset; ++a) stage(b * side + a, b * side + a);
                          });
        }
    }
    tile_op_logging = false;
}

// The ops cb_tile_dispatch's tiles have performed since the last call, in
// order, up to `capacity` of them into `out`; how many there were.
unsigned cb_tile_ops_take(unsigned* out, unsigned capacity) {
    unsigned n = (unsigned)tile_op_log.size();
    for (unsigned k = 0; k < n && k < capacity; ++k) out[k] = tile_op_log[k];
    tile_op_log.clear();
    return n;
}
}

// ---- kernels/bvh/bvh.cuh and rays.cuh on the CPU ----
#include "rays.cuh"
#include "proximity.cuh"

#include <algorithm>
#include <vector>

namespace {
// The build as the device will do it, step by step on the host: Morton codes
// of triangle centroids, sort, Karras's hierarchy, leaf boxes, refit.
std::vector<BvhNode> build(Points pos, const unsigned* tris, int n) {
    std::vector<Box3> boxes(n);
    Box3 scene = box_empty();
    for (int p = 0; p < n; ++p) {
        boxes[p] = triangle_box(pos, tris, p);
        scene = box_union(scene, boxes[p]);
    }
    std::vector<std::pair<unsigned, int>> keyed(n);
    for (int p = 0; p < n; ++p) {
        Vec3 c = (boxes[p].lo + boxes[p].hi) * 0.5f;
        keyed[p] = {morton3(c, scene), p};
    }
    std::sort(keyed.begin(), keyed.end());
    std::vector<unsigned> codes(n);
    for (int k = 0; k < n; ++k) codes[k] = keyed[k].first;
    std::vector<BvhNode> nodes(n == 1 ? 1 : 2 * n - 1);
    if (n == 1) {
        nodes[0] = BvhNode{-1, -1, -1, keyed[0].second, boxes[keyed[0].second]};
        return nodes;
    }
    for (int k = 0; k < n; ++k) nodes[n - 1 + k] = BvhNode{-1, -1, -1, keyed[k].second, boxes[keyed[k].second]};
    for (int i = 0; i < n - 1; ++i) {
        int l, r;
        karras_children(codes.data(), n, i, &l, &r);
        nodes[i].left = l;
        nodes[i].right = r;
        nodes[i].primitive = -1;
        nodes[i].box = box_empty();
        nodes[l].parent = i;
        nodes[r].parent = i;
    }
    nodes[0].parent = -1;
    std::vector<unsigned> counters(n - 1, 0u);
    for (int k = 0; k < n; ++k) {
        int at = n - 1 + k;
        while ((at = refit_up(nodes.data(), counters.data(), at)) >= 0) {
        }
    }
    return nodes;
}
}  // namespace

extern "C" {
// Sorts n keys (and values) by the device's bitonic passes, run in order on
// the host; n need not be a power of two (padded here).
void cb_bitonic_sort(unsigned* keys, int* values, unsigned n) {
    unsigned n2 = 1;
    while (n2 < n) n2 *= 2;
    std::vector<unsigned> k(keys, keys + n);
    std::vector<int> v(values, values + n);
    k.resize(n2, 0xFFFFFFFFu);
    v.resize(n2, 0x7FFFFFFF);
    for (unsigned size = 2; size <= n2; size *= 2)
        for (unsigned j = size / 2; j >= 1; j /= 2)
            for (unsigned i = 0; i < n2; ++i) bitonic_step(k.data(), v.data(), i, j, size);
    std::copy(k.begin(), k.begin() + n, keys);
    std::copy(v.begin(), v.begin() + n, values);
}

void cb_ray_target(const float* o, const float* d, float t, const float* n, float offset, float* out) { store(ray_target(load(o), load(d), t, load(n), offset), out); }

void cb_surface_velocity(const float* q, const float* a, const float* b, const float* c, const float* va, const float* vb, const float* vc, float* out) {
    store(surface_velocity(load(q), load(a), load(b), load(c), load(va), load(vb), load(vc)), out);
}

void cb_facing_normal(const float* a, const float* b, const float* c, const float* d, float* out) { store(facing_normal(load(a), load(b), load(c), load(d)), out); }

int cb_ray_triangle(const float* org, const float* dir, const float* a, const float* b, const float* c, float tmax, float* t) {
    return ray_triangle(load(org), load(dir), load(a), load(b), load(c), tmax, t) ? 1 : 0;
}

// Builds the BVH over the triangles and traces every ray; also checks the
// tree (every primitive in exactly one leaf, boxes containing their
// children). Returns the tree's depth, or -1 when the tree is malformed.
int cb_bvh_trace(const float* positions, const unsigned* tris, int n_tris, const float* orgs, const float* dirs, const int* skips, int n_rays, float tmax,
                 int* hit, float* t, int* overflowed) {
    std::vector<BvhNode> nodes = build(Points{positions, 3}, tris, n_tris);
    std::vector<int> seen(n_tris, 0);
    int depth = 0;
    for (size_t k = 0; k < nodes.size(); ++k) {
        const BvhNode& nd = nodes[k];
        if (nd.primitive >= 0) {
            seen[nd.primitive]++;
            int d = 0;
            for (int at = (int)k; nodes[at].parent >= 0; at = nodes[at].parent) ++d;
            depth = std::max(depth, d);
        } else {
            for (int ch : {nd.left, nd.right}) {
                const Box3& b = nodes[ch].box;
                if (b.lo.x < nd.box.lo.x || b.lo.y < nd.box.lo.y || b.lo.z < nd.box.lo.z || b.hi.x > nd.box.hi.x || b.hi.y > nd.box.hi.y || b.hi.z > nd.box.hi.z) return -1;
                if (nodes[ch].parent != (int)k) return -1;
            }
        }
    }
    for (int p = 0; p < n_tris; ++p)
        if (seen[p] != 1) return -1;
    for (int r = 0; r < n_rays; ++r) {
        RayHit h = bvh_trace(nodes.data(), Points{positions, 3}, tris, load(orgs + 3 * r), load(dirs + 3 * r), tmax, skips[r]);
        hit[r] = h.primitive;
        t[r] = h.t;
        overflowed[r] = h.overflowed;
    }
    return depth;
}

// Sizes of t3's host-filled structs.
void cb_ray_layout_sizes(unsigned* out) {
    out[0] = sizeof(RayParams);
    out[1] = sizeof(Box3);
    out[2] = sizeof(BvhNode);
}

// The contact t3's `ray_contacts` kernel gives every cloth vertex, with the
// BVHs built as the device builds them (Morton order, Karras hierarchy):
// body (n_body_tris 0: none; body_vel null: at rest) and, with
// n_cloth_tris > 0, the cloth over its current positions x (4 floats a
// vertex, w = 1/m, 0 pinned). Per vertex: kind (0 none, 1 body, 2 cloth),
// ray (0 velocity, 1 anti-normal, 2 inside), normal, distance (W), target,
// surface velocity, and two rays of 5 floats (direction, length, hit).
// Returns the vertices whose queries overflowed.
int cb_ray_contacts(const float* body_pos, const unsigned* body_tris, unsigned n_body_tris, const float* body_vel, const unsigned* part_starts, unsigned n_starts,
                    const float* x, const float* v, const float* normals, unsigned n, const unsigned* cloth_tris, unsigned n_cloth_tris, float ray_length,
                    int swept, float dt, float offset, const unsigned* weld_root, int* kind, int* ray, float* normal, float* distance, float* target,
                    float* surface, float* rays) {
    std::vector<BvhNode> body_nodes, cloth_nodes;
    std::vector<Vec3> body_normals;
    if (n_body_tris > 0) {
        body_nodes = build(Points{body_pos, 3}, body_tris, (int)n_body_tris);
        for (unsigned p = 0; p < n_body_tris; ++p) body_normals.push_back(face_normal(Points{body_pos, 3}, body_tris, p));
    }
    if (n_cloth_tris > 0) cloth_nodes = build(Points{x, 4}, cloth_tris, (int)n_cloth_tris);
    RayWorld w = {n_body_tris > 0 ? body_nodes.data() : nullptr,
                  Points{body_pos, 3},
                  body_tris,
                  body_normals.data(),
                  Points{body_vel, 3},
                  part_starts,
                  n_starts,
                  n_cloth_tris > 0 ? cloth_nodes.data() : nullptr,
                  Points{x, 4},
                  Points{v, 4},
                  cloth_tris,
                  ray_length,
                  (unsigned)swept,
                  dt,
                  offset,
                  weld_root};  // null: no weld groups
    int overflowed = 0;
    for (unsigned i = 0; i < n; ++i) {
        CastRay cast[2];
        RayContact c = vertex_contact(w, i, load(x + 4 * i), load(v + 4 * i), load(normals + 4 * i), x[4 * i + 3] == 0.f, cast);
        kind[i] = c.kind;
        ray[i] = c.ray;
        store(c.normal, normal + 3 * i);
        distance[i] = c.distance;
        store(c.target, target + 3 * i);
        store(c.surface_velocity, surface + 3 * i);
        for (int r = 0; r < 2; ++r) {
            float* o = rays + 10 * i + 5 * r;
            store(cast[r].direction, o);
            o[3] = cast[r].length;
            o[4] = cast[r].hit;
        }
        overflowed += c.overflowed;
    }
    return overflowed;
}

// The rebuild rule's measure (`internal_area` of bvh.cu): the sum of the
// internal nodes' surface areas of the tree built over positions `a` and
// refit to `b` (out[0]) and of the tree built over `b` (out[1]); stride 3.
void cb_bvh_refit_areas(const float* a, const float* b, const unsigned* tris, int n_tris, double* out) {
    auto internal = [](const std::vector<BvhNode>& nodes, int n) {
        double sum = 0.0;
        for (int i = 0; i + 1 < n; ++i) sum += box_area(nodes[i].box);
        return sum;
    };
    std::vector<BvhNode> nodes = build(Points{a, 3}, tris, n_tris);
    std::vector<unsigned> counters(n_tris > 1 ? n_tris - 1 : 1, 0u);
    for (int k = 0; k < n_tris; ++k) {
        int at = n_tris == 1 ? 0 : n_tris - 1 + k;
        nodes[at].box = triangle_box(Points{b, 3}, tris, (unsigned)nodes[at].primitive);
    }
    for (int k = 0; k < n_tris; ++k) {
        int at = n_tris - 1 + k;
        while ((at = refit_up(nodes.data(), counters.data(), at)) >= 0) {
        }
    }
    out[0] = internal(nodes, n_tris);
    out[1] = internal(build(Points{b, 3}, tris, n_tris), n_tris);
}

// The proximity contact's pair arithmetic (proximity.cuh) on four points:
// x0 and u 12 floats each (four vertices), inv_mass 4. kind 1: vertex 0
// against triangle 1 2 3, else edge 0 1 against edge 2 3, weighted at the
// nearest points of x0. cb_pair_impact: whether the step's motion makes the
// pair meet, the hit's weights (4) and normal (3); cb_pair_repulsion: each
// vertex's change of step velocity (12), whether it acted.
static ProximityPair pair_at(int kind, const float* x0) {
    Vec3 p[4] = {load(x0), load(x0 + 3), load(x0 + 6), load(x0 + 9)};
    if (kind == 1) return vertex_triangle_pair(0, 1, 2, 3, closest_weights_on_triangle(p[0], p[1], p[2], p[3]));
    float s, r;
    closest_on_segments(p[0], p[1], p[2], p[3], &s, &r);
    return edge_edge_pair(0, 1, 2, 3, s, r);
}

int cb_pair_impact(int kind, const float* x0, const float* u, float dt, float* w, float* normal) {
    Vec3 p[4] = {load(x0), load(x0 + 3), load(x0 + 6), load(x0 + 9)}, m[4] = {load(u), load(u + 3), load(u + 6), load(u + 9)};
    ProximityPair hit;
    Vec3 n;
    if (!pair_impact(pair_at(kind, x0), p, m, dt, &hit, &n)) return 0;
    for (int k = 0; k < 4; ++k) w[k] = hit.w[k];
    store(n, normal);
    return 1;
}

int cb_pair_repulsion(int kind, const float* x0, const float* u, const float* inv_mass, float dt, float h, float friction, float* du) {
    Vec3 p[4] = {load(x0), load(x0 + 3), load(x0 + 6), load(x0 + 9)}, m[4] = {load(u), load(u + 3), load(u + 6), load(u + 9)}, d[4];
    bool acted = pair_repulsion(pair_at(kind, x0), p, m, inv_mass, dt, h, friction, d);
    for (int k = 0; k < 4; ++k) store(d[k], du + 3 * k);
    return acted ? 1 : 0;
}

// proximity.cuh's cubic root finder on c (constant first): how many roots in [0, 1], into roots.
int cb_cubic_roots_in_unit(const float* c, float* roots) { return cubic_roots_in_unit(c, roots); }

// The size of one ProximityPair, for the layout the kernels share with src/backends/cuda_rays/proximity.rs.
unsigned cb_proximity_pair_size() { return (unsigned)sizeof(ProximityPair); }

// The kernels' count of continuous-test sweeps (the counters' layout and the last, counting sweep).
unsigned cb_proximity_sweeps() { return PROXIMITY_SWEEPS; }

// The proximity stage as t3's kernels run it (bvh.cu: refit_swept,
// proximity_begin, _pairs, _unite, _parts, _largest, _untangle, _repel,
// _impacts, _mean, _end), one thread after
// another on the CPU: the tree built over x0 and refit over the step, then
// `plan`, the launch order src/backends/cuda_rays/proximity.rs's
// launch_plan gives the device ((op, argument) pairs, n_ops of them),
// interpreted. x0, x, v: 4n floats (x0's w the inverse mass); sides as that
// file's triangle_sides gives them, pieces as untangle.rs's pieces. x and
// v changed in place; counts: repulsions, impacts, still meeting after the
// last sweep, pairs, vertices untangled, cuts; returns 1 where a traversal
// overflowed.
int cb_proximity_step(unsigned n, const float* x0, float* x, float* v, const unsigned* tris, unsigned n_tris, const unsigned* edges, const unsigned* tri_edges,
                      const unsigned* edge_first_tri, unsigned n_edges, const unsigned* weld_root, const unsigned* pieces, float dt, float h, float friction,
                      float untangle_speed, const unsigned* plan, unsigned n_ops, unsigned* counts) {
    const int nt = (int)n_tris;
    std::vector<BvhNode> nodes = build(Points{x0, 4}, tris, nt);
    std::vector<unsigned> counters(nt > 1 ? nt - 1 : 1, 0u);
    for (int k = 0; k < nt; ++k) {
        int at = nt == 1 ? 0 : nt - 1 + k;
        unsigned t = (unsigned)nodes[at].primitive;
        nodes[at].box = box_union(triangle_box(Points{x0, 4}, tris, t), triangle_box(Points{x, 4}, tris, t));
    }
    for (int k = 0; nt > 1 && k < nt; ++k) {
        int at = nt - 1 + k;
        while ((at = refit_up(nodes.data(), counters.data(), at)) >= 0) {
        }
    }
    float inv_dt = 1.f / dt;
    std::vector<float> u(4 * n), acc(4 * n, 0.f);
    PairInputs in = {Points{x0, 4}, Points{x, 4}, nodes.data(), tris, edges, tri_edges, edge_first_tri, weld_root, n, n_edges, h};
    std::vector<ProximityPair> pairs;
    std::vector<ProximityCut> cuts;
    std::vector<unsigned> edge_cut(n_edges, 0u), parts(n), sizes(n), exempt(n);
    std::vector<unsigned long long> claims(n);
    auto serial_cas = [](unsigned* word, unsigned expected, unsigned desired) {
        unsigned old = *word;
        if (old == expected) *word = desired;
        return old;
    };
    unsigned untangled = 0;
    int overflowed = 0;
    auto add = [&](const ProximityPair& q, const Vec3* du) {
        for (int k = 0; k < 4; ++k) {
            if (du[k].x == 0.f && du[k].y == 0.f && du[k].z == 0.f) continue;
            float* a = &acc[4 * q.v[k]];
            a[0] += du[k].x;
            a[1] += du[k].y;
            a[2] += du[k].z;
            a[3] += 1.f;
        }
    };
    Points px0{x0, 4}, pu{u.data(), 4};
    unsigned repulsions = 0, caught[PROXIMITY_SWEEPS + 1] = {0};
    // The plan's ops, as bvh.cu's kernels of the same names do them.
    for (unsigned o = 0; o < n_ops; ++o) {
        unsigned op = plan[2 * o], arg = plan[2 * o + 1];
        if (op == 0) {  // proximity_begin
            for (unsigned i = 0; i < n; ++i) {
                for (int c = 0; c < 3; ++c) u[4 * i + c] = (x[4 * i + c] - x0[4 * i + c]) * inv_dt;
                for (int c = 0; c < 4; ++c) acc[4 * i + c] = 0.f;
                parts[i] = i;
                sizes[i] = exempt[i] = 0u;
                claims[i] = 0ull;
            }
        } else if (op == 1) {  // proximity_pairs
            for (unsigned i = 0; i < n + n_edges; ++i) {
                unsigned cut = 0u;
                overflowed |= candidate_pairs(in, i, [&](ProximityPair p) { pairs.push_back(p); }, [&](unsigned e, unsigned t) {
                    cut = 1u;
                    cuts.push_back(ProximityCut{e, t});
                });
                if (i >= n) edge_cut[i - n] = cut;
            }
        } else if (op >= 6 && op <= 9 && cuts.empty()) {  // the untangling, on a step with no cut
        } else if (op == 6) {  // proximity_unite
            for (unsigned i = 0; i < n; ++i)
                if (weld_root[i] != 0xffffffffu && weld_root[i] != i) join_parts(parts.data(), i, weld_root[i], serial_cas);
            for (unsigned e = 0; e < n_edges; ++e)
                if (!edge_cut[e]) join_parts(parts.data(), edges[2 * e], edges[2 * e + 1], serial_cas);
        } else if (op == 7) {  // proximity_parts
            for (unsigned i = 0; i < n; ++i) ++sizes[parts[i] = part_root(parts.data(), i)];
        } else if (op == 8) {  // proximity_largest
            for (unsigned i = 0; i < n; ++i) {
                unsigned long long c = part_claim(sizes[parts[i]], parts[i]);
                if (c > claims[pieces[i]]) claims[pieces[i]] = c;
            }
        } else if (op == 9) {  // proximity_untangle
            UntangleInputs un = {px0, tris, edges, cuts.data(), (unsigned)cuts.size(), parts.data(), claims.data(), pieces};
            for (unsigned i = 0; i < n; ++i) {
                Vec3 at, towards;
                if (!tangled(un, i) || !nearest_cut_side(un, i, &at, &towards)) continue;
                exempt[i] = 1u;
                store(untangled_velocity(load(x0 + 4 * i), load(&u[4 * i]), at, towards, h, dt, untangle_speed, x0[4 * i + 3] > 0.f), &u[4 * i]);
                ++untangled;
            }
        } else if (op == 2) {  // proximity_repel
            for (const ProximityPair& q : pairs) {
                if (pair_exempt(q, exempt.data())) continue;
                Vec3 p0[4], m[4], du[4];
                float w[4];
                gather_pair(q, px0, pu, p0, m, w);
                if (pair_repulsion(q, p0, m, w, dt, h, friction, du)) {
                    if (arg == 0) ++repulsions;
                    add(q, du);
                }
            }
        } else if (op == 3) {  // proximity_mean
            for (unsigned i = 0; i < n; ++i) {
                float* a = &acc[4 * i];
                if (a[3] > 0.f)
                    for (int c = 0; c < 3; ++c) u[4 * i + c] += a[c] / a[3];
                a[0] = a[1] = a[2] = a[3] = 0.f;
            }
        } else if (op == 4) {  // proximity_impacts
            if (arg > PROXIMITY_SWEEPS || (arg > 0 && caught[arg - 1] == 0)) continue;
            for (const ProximityPair& q : pairs) {
                if (pair_exempt(q, exempt.data())) continue;
                Vec3 p0[4], m[4], du[4];
                float w[4];
                gather_pair(q, px0, pu, p0, m, w);
                if (!pair_stop(q, p0, m, w, dt, du)) continue;
                ++caught[arg];
                if (arg < PROXIMITY_SWEEPS) add(q, du);
            }
        } else {  // proximity_end
            for (unsigned i = 0; i < n; ++i) {
                Vec3 before = (load(x + 4 * i) - load(x0 + 4 * i)) * inv_dt;
                Vec3 du = load(&u[4 * i]) - before;
                if (du.x == 0.f && du.y == 0.f && du.z == 0.f) continue;
                store(load(x0 + 4 * i) + load(&u[4 * i]) * dt, x + 4 * i);
                store(load(v + 4 * i) + du, v + 4 * i);
            }
        }
    }
    unsigned impacts = 0;
    for (unsigned s = 0; s < PROXIMITY_SWEEPS; ++s) impacts += caught[s];
    counts[0] = repulsions;
    counts[1] = impacts;
    counts[2] = caught[PROXIMITY_SWEEPS];
    counts[3] = (unsigned)pairs.size();
    counts[4] = untangled;
    counts[5] = (unsigned)cuts.size();
    return overflowed;
}
}
