// Linear-blend skinning of one body vertex: the arithmetic of bvh.cu's
// skin_body, also built for the CPU (host_check.cpp) so tests can compare it
// with the f64 reference (src/inputs/body/skin.rs).
#pragma once

#if defined(__CUDACC__)
#define CB_SKIN_HD __host__ __device__ __forceinline__
#define CB_SKIN_WEIGHT(bits) __uint_as_float(bits)
#else
#include <cstring>
#define CB_SKIN_HD inline
inline float cb_skin_weight(unsigned bits) {
    float w;
    std::memcpy(&w, &bits, sizeof w);
    return w;
}
#define CB_SKIN_WEIGHT(bits) cb_skin_weight(bits)
#endif

// rest: 3 floats; influences: 8 joint indices then 8 weights (f32 bits);
// joints: 12 floats (three rows of a 3x4 matrix) each; out: 3 floats.
CB_SKIN_HD void skin_vertex(const float* rest, const unsigned* influences, const float* joints, float* out) {
    float m[12];
    for (int e = 0; e < 12; ++e) m[e] = 0.f;
    for (int k = 0; k < 8; ++k) {
        float w = CB_SKIN_WEIGHT(influences[8 + k]);
        if (w != 0.f) {
            const float* J = joints + 12u * influences[k];
            for (int e = 0; e < 12; ++e) m[e] += J[e] * w;
        }
    }
    for (int r = 0; r < 3; ++r) out[r] = m[4 * r] * rest[0] + m[4 * r + 1] * rest[1] + m[4 * r + 2] * rest[2] + m[4 * r + 3];
}
