// t3's collision detection of one cloth vertex, written once for the device
// (kernels/bvh/bvh.cu, `ray_contacts`) and the CPU tests (kernels/host_check.cpp,
// tests/ray_contacts.rs): the f32 mirror of `detect` in
// src/collision/rays.rs, over the linear BVHs of bvh.cuh.
//
// A vertex inside the body (parity of three rays, part by part) goes to the
// nearest surface of its part; otherwise it casts a ray along its velocity
// relative to the body surface nearest it, of the scene's length (fixed, or
// grown by |v_rel| dt when swept), and, if that hits nothing, one opposite to
// its normal. A hit on a body triangle, or on a cloth triangle not incident
// to the vertex, fills the XYZW collision buffer (normal, distance) and the
// contact the response acts on.
#pragma once
#include "bvh.cuh"

// Triangle p's unit normal (zero for a degenerate one): the body's outward
// normals, as src/collision/rays.rs's face_normals.
CB_HD Vec3 face_normal(Points pos, const unsigned* tris, unsigned p) {
    Vec3 a = point(pos, tris[3 * p]), b = point(pos, tris[3 * p + 1]), c = point(pos, tris[3 * p + 2]);
    Vec3 n = cross(b - a, c - a);
    float l = length(n);
    return l > 0.f ? n / l : v3(0.f, 0.f, 0.f);
}

// closest_point_triangle of src/geometry.rs (Ericson 5.1.5), in f32.
CB_HD Vec3 closest_point_triangle(Vec3 p, Vec3 a, Vec3 b, Vec3 c) {
    Vec3 ab = b - a, ac = c - a, ap = p - a;
    float d1 = dot(ab, ap), d2 = dot(ac, ap);
    if (d1 <= 0.f && d2 <= 0.f) return a;
    Vec3 bp = p - b;
    float d3 = dot(ab, bp), d4 = dot(ac, bp);
    if (d3 >= 0.f && d4 <= d3) return b;
    float vc = d1 * d4 - d3 * d2;
    if (vc <= 0.f && d1 >= 0.f && d3 <= 0.f) return a + ab * (d1 / (d1 - d3));
    Vec3 cp = p - c;
    float d5 = dot(ab, cp), d6 = dot(ac, cp);
    if (d6 >= 0.f && d5 <= d6) return c;
    float vb = d5 * d2 - d1 * d6;
    if (vb <= 0.f && d2 >= 0.f && d6 <= 0.f) return a + ac * (d2 / (d2 - d6));
    float va = d3 * d6 - d5 * d4;
    if (va <= 0.f && (d4 - d3) >= 0.f && (d5 - d6) >= 0.f) return b + (c - b) * ((d4 - d3) / ((d4 - d3) + (d5 - d6)));
    float denom = 1.f / (va + vb + vc);
    return a + ab * (vb * denom) + ac * (vc * denom);
}

CB_HD float box_distance_sq(Box3 b, Vec3 p) {
    Vec3 d = vmax(vmax(b.lo - p, p - b.hi), v3(0.f, 0.f, 0.f));
    return dot(d, d);
}

CB_HD bool box_contains(Box3 b, Vec3 p) { return p.x >= b.lo.x && p.y >= b.lo.y && p.z >= b.lo.z && p.x <= b.hi.x && p.y <= b.hi.y && p.z <= b.hi.z; }

// Which part triangle t belongs to: parts start at `part_starts` (the first
// part at triangle 0 is not listed), as TriMesh::part_of.
CB_HD int part_of(const unsigned* part_starts, unsigned n_starts, unsigned t) {
    int k = 0;
    for (unsigned s = 0; s < n_starts; ++s) k += part_starts[s] <= t ? 1 : 0;
    return k;
}

struct Closest {
    int primitive;  // -1: none within the limit
    Vec3 q;
    float d2;
    int overflowed;
};

// The closest point to p on the triangles of part `part` (-1: any) within
// sqrt(limit2) (Bvh::closest_point_where): nearer child first.
CB_HD Closest bvh_closest(const BvhNode* nodes, Points pos, const unsigned* tris, const unsigned* part_starts, unsigned n_starts, int part, Vec3 p,
                          float limit2) {
    Closest best = {-1, p, limit2, 0};
    int stack[BVH_STACK];
    int top = 0;
    stack[top++] = 0;
    while (top > 0) {
        const BvhNode& nd = nodes[stack[--top]];
        if (box_distance_sq(nd.box, p) > best.d2) continue;
        if (nd.primitive >= 0) {
            unsigned t = (unsigned)nd.primitive;
            if (part >= 0 && part_of(part_starts, n_starts, t) != part) continue;
            Vec3 q = closest_point_triangle(p, point(pos, tris[3 * t]), point(pos, tris[3 * t + 1]), point(pos, tris[3 * t + 2]));
            Vec3 d = q - p;
            float d2 = dot(d, d);
            if (d2 < best.d2 || (best.primitive < 0 && d2 <= best.d2)) best = Closest{nd.primitive, q, d2, best.overflowed};
            continue;
        }
        if (top + 2 > BVH_STACK) {
            best.overflowed = 1;
            continue;
        }
        float dl = box_distance_sq(nodes[nd.left].box, p), dr = box_distance_sq(nodes[nd.right].box, p);
        // The nearer child is popped first.
        stack[top++] = dl < dr ? nd.right : nd.left;
        stack[top++] = dl < dr ? nd.left : nd.right;
    }
    return best;
}

// Crossings a ray can count (a body part's surfaces along one ray); more
// marks the test overflowed and the vertex outside.
#define RAY_CROSSINGS 32
// Parts a body may have for t3 (the host refuses more).
#define RAY_PARTS 16

// Which closed part of the body contains p (inside_closed_parts of
// src/geometry.rs), or -1: every crossing of three fixed rays, sorted, hits
// within 1 um of the last one counted taken as one crossing (a ray through
// a shared edge); odd counts vote, two votes of three decide.
CB_HD int inside_part(const BvhNode* nodes, Points pos, const unsigned* tris, const unsigned* part_starts, unsigned n_starts, Vec3 p, int* overflowed) {
    if (!box_contains(nodes[0].box, p)) return -1;
    const Vec3 dirs[3] = {v3(0.5773f, 0.5774f, 0.5772f), v3(-0.7071f, 0.0012f, 0.7071f), v3(0.0013f, -0.8944f, 0.4472f)};
    unsigned char votes[RAY_PARTS];
    unsigned parts = n_starts + 1;
    for (unsigned k = 0; k < parts; ++k) votes[k] = 0;
    for (int r = 0; r < 3; ++r) {
        Vec3 d = dirs[r];
        // The CPU's directions are not unit length either: the same t scale.
        Vec3 inv = v3(1.f / d.x, 1.f / d.y, 1.f / d.z);
        float ts[RAY_CROSSINGS];
        int ps[RAY_CROSSINGS];
        int count = 0;
        int stack[BVH_STACK];
        int top = 0;
        stack[top++] = 0;
        while (top > 0) {
            const BvhNode& nd = nodes[stack[--top]];
            if (!ray_box(p, inv, nd.box, 3.0e38f)) continue;
            if (nd.primitive >= 0) {
                unsigned t = (unsigned)nd.primitive;
                float th;
                if (ray_triangle(p, d, point(pos, tris[3 * t]), point(pos, tris[3 * t + 1]), point(pos, tris[3 * t + 2]), 3.0e38f, &th)) {
                    if (count == RAY_CROSSINGS) {
                        *overflowed = 1;
                        return -1;
                    }
                    // Insertion in order of t.
                    int at = count++;
                    while (at > 0 && ts[at - 1] > th) {
                        ts[at] = ts[at - 1];
                        ps[at] = ps[at - 1];
                        --at;
                    }
                    ts[at] = th;
                    ps[at] = part_of(part_starts, n_starts, t);
                }
                continue;
            }
            if (top + 2 > BVH_STACK) {
                *overflowed = 1;
                return -1;
            }
            stack[top++] = nd.left;
            stack[top++] = nd.right;
        }
        unsigned crossings[RAY_PARTS];
        for (unsigned k = 0; k < parts; ++k) crossings[k] = 0;
        float last = -3.0e38f;
        for (int h = 0; h < count; ++h) {
            if (ts[h] - last > 1e-6f) {
                crossings[ps[h]]++;
                last = ts[h];
            }
        }
        for (unsigned k = 0; k < parts; ++k) votes[k] += (unsigned char)(crossings[k] % 2u);
    }
    for (unsigned k = 0; k < parts; ++k)
        if (votes[k] >= 2) return (int)k;
    return -1;
}

// What the rays are traced over. A null `body_nodes` means no body, a null
// `cloth_nodes` no cloth-cloth collision, a null `body_velocity.p` a body at
// rest.
struct RayWorld {
    const BvhNode* body_nodes;
    Points body_positions;
    const unsigned* body_triangles;
    const Vec3* body_normals;  // per body triangle, outward
    Points body_velocity;      // per body-mesh vertex, m/s
    const unsigned* part_starts;
    unsigned part_start_count;
    const BvhNode* cloth_nodes;
    Points cloth_positions;  // the positions detection runs on (after integration)
    Points cloth_velocity;
    const unsigned* cloth_triangles;
    float ray_length;  // m
    unsigned swept;    // the ray grows by |v_rel| dt
    float dt;          // s
    float offset;      // m
    // Per cloth vertex, its weld group's root (0xffffffff: none): the
    // group's triangles are no obstacle to its members (sewn, they are one
    // point); null: no seams.
    const unsigned* cloth_weld_root;
};

enum ContactKind { CONTACT_NONE = 0, CONTACT_BODY = 1, CONTACT_CLOTH = 2 };
// Which test made a contact: the ray along the velocity, the one opposite
// the normal, or the inside test.
enum ContactRay { RAY_VELOCITY = 0, RAY_ANTI_NORMAL = 1, RAY_INSIDE = 2 };

struct RayContact {
    int kind;  // ContactKind
    int ray;   // ContactRay
    Vec3 normal;
    float distance;  // the buffer's W: m to the hit (or to the nearest surface when inside); -1 none
    Vec3 target;     // where the response puts the vertex, m
    Vec3 surface_velocity;
    int overflowed;
};

// One cast ray, for the recordings: direction (zero: not cast), length, and
// distance to the hit (-1: none).
struct CastRay {
    Vec3 direction;
    float length;
    float hit;
};

struct Hit {
    int kind;
    float t;
    Vec3 normal;
    Vec3 surface_velocity;
};

// One ray against body and cloth (`cast` of src/collision/rays.rs): the
// nearer hit, the cloth only nearer than the body.
CB_HD Hit cast_ray(const RayWorld& w, unsigned vertex, Vec3 o, Vec3 d, float len, int* overflowed) {
    Hit best = {CONTACT_NONE, len, v3(0.f, 0.f, 0.f), v3(0.f, 0.f, 0.f)};
    if (w.body_nodes) {
        RayHit h = bvh_trace(w.body_nodes, w.body_positions, w.body_triangles, o, d, len, -1);
        *overflowed |= h.overflowed;
        if (h.primitive >= 0) {
            unsigned p = (unsigned)h.primitive;
            best.kind = CONTACT_BODY;
            best.t = h.t;
            best.normal = w.body_normals[p];
            if (w.body_velocity.p) {
                const unsigned* t = w.body_triangles + 3 * p;
                best.surface_velocity = surface_velocity(o + d * h.t, point(w.body_positions, t[0]), point(w.body_positions, t[1]), point(w.body_positions, t[2]),
                                                         point(w.body_velocity, t[0]), point(w.body_velocity, t[1]), point(w.body_velocity, t[2]));
            }
        }
    }
    if (w.cloth_nodes) {
        RayHit h = bvh_trace(w.cloth_nodes, w.cloth_positions, w.cloth_triangles, o, d, best.t, (int)vertex, w.cloth_weld_root);
        *overflowed |= h.overflowed;
        if (h.primitive >= 0) {
            const unsigned* t = w.cloth_triangles + 3 * (unsigned)h.primitive;
            Vec3 a = point(w.cloth_positions, t[0]), b = point(w.cloth_positions, t[1]), c = point(w.cloth_positions, t[2]);
            best.kind = CONTACT_CLOTH;
            best.t = h.t;
            best.normal = facing_normal(a, b, c, d);
            best.surface_velocity =
                surface_velocity(o + d * h.t, a, b, c, point(w.cloth_velocity, t[0]), point(w.cloth_velocity, t[1]), point(w.cloth_velocity, t[2]));
        }
    }
    return best;
}

// collision::rays::RECOVERY_DIRECTION_MIN (m) and recovery_normal: an
// inside vertex goes out along its direction to its nearest surface point,
// which does not depend on the face the query returned where that point is
// on an edge or a corner (f32 and f64 tie there).
#define RECOVERY_DIRECTION_MIN 1e-4f
CB_HD Vec3 recovery_normal(Vec3 o, Vec3 q, Vec3 face_normal) {
    Vec3 to_surface = q - o;
    float d = length(to_surface);
    if (d < RECOVERY_DIRECTION_MIN || dot(to_surface, face_normal) <= 0.f) return face_normal;
    return to_surface / d;
}

// The contact of cloth vertex `i` at o, moving at v, of normal `normal`
// (`pinned`: none). `rays` (may be null) gets the two rays as cast.
CB_HD RayContact vertex_contact(const RayWorld& w, unsigned i, Vec3 o, Vec3 v, Vec3 normal, bool pinned, CastRay* rays) {
    RayContact c = {CONTACT_NONE, RAY_VELOCITY, v3(0.f, 0.f, 0.f), -1.f, o, v3(0.f, 0.f, 0.f), 0};
    if (rays) {
        rays[0] = CastRay{v3(0.f, 0.f, 0.f), 0.f, -1.f};
        rays[1] = rays[0];
    }
    if (pinned) return c;
    if (w.body_nodes) {
        int part = inside_part(w.body_nodes, w.body_positions, w.body_triangles, w.part_starts, w.part_start_count, o, &c.overflowed);
        if (part >= 0) {
            Closest q = bvh_closest(w.body_nodes, w.body_positions, w.body_triangles, w.part_starts, w.part_start_count, part, o, 3.0e38f);
            c.overflowed |= q.overflowed;
            if (q.primitive >= 0) {
                unsigned p = (unsigned)q.primitive;
                const unsigned* t = w.body_triangles + 3 * p;
                c.kind = CONTACT_BODY;
                c.ray = RAY_INSIDE;
                c.normal = recovery_normal(o, q.q, w.body_normals[p]);
                c.distance = sqrtf(q.d2);
                c.target = q.q + c.normal * w.offset;
                if (w.body_velocity.p)
                    c.surface_velocity = surface_velocity(q.q, point(w.body_positions, t[0]), point(w.body_positions, t[1]), point(w.body_positions, t[2]),
                                                          point(w.body_velocity, t[0]), point(w.body_velocity, t[1]), point(w.body_velocity, t[2]));
                return c;
            }
        }
    }
    // The body's surface velocity near the vertex: rays go along the
    // velocity relative to it.
    Vec3 body_here = v3(0.f, 0.f, 0.f);
    if (w.body_nodes && w.body_velocity.p) {
        float reach = w.ray_length + (length(v) + 1.f) * w.dt;
        float limit = 4.f * reach;
        Closest q = bvh_closest(w.body_nodes, w.body_positions, w.body_triangles, w.part_starts, w.part_start_count, -1, o, limit * limit);
        c.overflowed |= q.overflowed;
        if (q.primitive >= 0) {
            const unsigned* t = w.body_triangles + 3 * (unsigned)q.primitive;
            body_here = surface_velocity(q.q, point(w.body_positions, t[0]), point(w.body_positions, t[1]), point(w.body_positions, t[2]),
                                         point(w.body_velocity, t[0]), point(w.body_velocity, t[1]), point(w.body_velocity, t[2]));
        }
    }
    Vec3 relative = v - body_here;
    float speed = length(relative);
    float len = w.swept ? w.ray_length + speed * w.dt : w.ray_length;
    Vec3 dirs[2] = {speed > 1e-9f ? relative / speed : v3(0.f, 0.f, 0.f), -normal};
    for (int r = 0; r < 2; ++r) {
        Vec3 d = dirs[r];
        if (d.x == 0.f && d.y == 0.f && d.z == 0.f) continue;
        Hit h = cast_ray(w, i, o, d, len, &c.overflowed);
        if (rays) rays[r] = CastRay{d, len, h.kind != CONTACT_NONE ? h.t : -1.f};
        if (h.kind != CONTACT_NONE) {
            c.kind = h.kind;
            c.ray = r;
            c.normal = h.normal;
            c.distance = h.t;
            c.target = ray_target(o, d, h.t, h.normal, w.offset);
            c.surface_velocity = h.surface_velocity;
            return c;
        }
    }
    return c;
}

// The response to a contact (collision::respond): relative to the surface's
// velocity, then onto the target.
CB_HD void respond_to(RayContact c, float mu, float resilience, Vec3* x, Vec3* v) {
    if (c.kind == CONTACT_NONE) return;
    *v = c.surface_velocity + collision_response(*v - c.surface_velocity, c.normal, mu, resilience);
    *x = c.target;
}

// What the host sets for the ray kernels (src/backends/cuda/bvh.rs's RayParams; the
// step's dt, offset and response coefficients come in StepParams).
struct RayParams {
    float ray_length;  // m
    unsigned swept;
    unsigned has_body;
    unsigned has_body_velocity;
    unsigned self_collision;
    unsigned record_rays;
    unsigned part_start_count;
};
