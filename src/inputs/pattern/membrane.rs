//! Edge spring constants of a triangle mesh from a membrane's stretch
//! modulus E (N/m), fitted per triangle: the springs of a triangle under a
//! uniform small strain should store the energy an isotropic membrane of
//! modulus E and Poisson's ratio 1/3 (a spring network's own) stores. Each
//! edge e of direction c contributes k_e L_e² (a_e · ε)² / 2 with
//! a_e = (c_x², c_y², √2 c_x c_y) (Mandel notation); the three weights
//! w_e = k_e L_e² / A are the least-squares fit of Σ w_e a_e a_eᵀ to the
//! membrane's stiffness C. On an equilateral triangle the fit is exact and
//! gives Van Gelder's lumped k_e = E A / L_e²; on the mesher's irregular
//! triangles it corrects the lumped value's anisotropy. A weight the fit
//! makes negative (a very obtuse triangle) is dropped and the other two refit.

use glam::DVec2;
use std::collections::HashMap;

/// Poisson's ratio of the fitted membrane (an equilateral spring network's).
const POISSON: f64 = 1.0 / 3.0;

/// The membrane's plane-stress stiffness in Mandel notation, for modulus `e` (N/m).
fn membrane_stiffness(e: f64) -> [[f64; 3]; 3] {
    let s = e / (1.0 - POISSON * POISSON);
    [[s, s * POISSON, 0.0], [s * POISSON, s, 0.0], [0.0, 0.0, s * (1.0 - POISSON)]]
}

/// Least-squares weights of the rank-one forms `a_e a_eᵀ` (Frobenius) fitting `c`, among `active` edges.
fn fit(a: &[[f64; 3]; 3], c: &[[f64; 3]; 3], active: [bool; 3]) -> [f64; 3] {
    let dot = |u: &[f64; 3], v: &[f64; 3]| u[0] * v[0] + u[1] * v[1] + u[2] * v[2];
    let quad = |u: &[f64; 3]| (0..3).map(|i| (0..3).map(|j| u[i] * c[i][j] * u[j]).sum::<f64>()).sum::<f64>();
    let idx: Vec<usize> = (0..3).filter(|&k| active[k]).collect();
    let n = idx.len();
    // Normal equations: <a_i a_iᵀ, a_j a_jᵀ> = (a_i · a_j)², rhs a_iᵀ C a_i; Gaussian elimination on n <= 3.
    let mut m: Vec<Vec<f64>> = idx.iter().map(|&i| idx.iter().map(|&j| dot(&a[i], &a[j]).powi(2)).chain([quad(&a[i])]).collect()).collect();
    for col in 0..n {
        let pivot = (col..n).max_by(|&x, &y| m[x][col].abs().total_cmp(&m[y][col].abs())).expect("rows");
        m.swap(col, pivot);
        if m[col][col].abs() < 1e-300 {
            return [0.0; 3];
        }
        for row in 0..n {
            if row != col {
                let f = m[row][col] / m[col][col];
                for k in col..=n {
                    m[row][k] -= f * m[col][k];
                }
            }
        }
    }
    let mut w = [0.0; 3];
    for (r, &i) in idx.iter().enumerate() {
        w[i] = m[r][n] / m[r][r];
    }
    w
}

/// Each of a triangle's three edges' (a->b, b->c, c->a) spring constants, N/m.
pub fn triangle_edge_stiffness(p: [DVec2; 3], modulus: f64) -> [f64; 3] {
    let area = 0.5 * (p[1] - p[0]).perp_dot(p[2] - p[0]).abs();
    let edges = [p[1] - p[0], p[2] - p[1], p[0] - p[2]];
    let a = edges.map(|d| {
        let c = d.normalize_or_zero();
        [c.x * c.x, c.y * c.y, std::f64::consts::SQRT_2 * c.x * c.y]
    });
    let c = membrane_stiffness(modulus);
    let mut active = [true; 3];
    let mut w = fit(&a, &c, active);
    while let Some(k) = (0..3).find(|&k| active[k] && w[k] < 0.0) {
        active[k] = false;
        w = fit(&a, &c, active);
    }
    [0, 1, 2].map(|k| w[k].max(0.0) * area / edges[k].length_squared())
}

/// Every stretch spring's constant (N/m): the sum of its one or two
/// triangles' fitted contributions.
pub fn edge_stiffness(points: &[DVec2], triangles: &[[u32; 3]], stretch: &[[u32; 2]], modulus: f64) -> Vec<f64> {
    let mut per_edge: HashMap<(u32, u32), f64> = HashMap::new();
    for t in triangles {
        let k = triangle_edge_stiffness(t.map(|v| points[v as usize]), modulus);
        for e in 0..3 {
            let (a, b) = (t[e], t[(e + 1) % 3]);
            *per_edge.entry((a.min(b), a.max(b))).or_default() += k[e];
        }
    }
    stretch.iter().map(|e| per_edge.get(&(e[0].min(e[1]), e[0].max(e[1]))).copied().unwrap_or(0.0)).collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn an_equilateral_triangle_gets_van_gelders_lumped_constants() {
        let p = [DVec2::ZERO, DVec2::new(1.0, 0.0), DVec2::new(0.5, 3f64.sqrt() / 2.0)];
        let area = 3f64.sqrt() / 4.0;
        for k in triangle_edge_stiffness(p, 6.0) {
            assert!((k - 6.0 * area).abs() < 1e-12, "{k}");
        }
    }

    #[test]
    fn a_right_triangle_s_springs_store_the_membrane_s_energy_best_fit_and_none_negative() {
        let p = [DVec2::ZERO, DVec2::new(1.0, 0.0), DVec2::new(0.0, 1.0)];
        let k = triangle_edge_stiffness(p, 6.0);
        assert!(k.iter().all(|k| *k >= 0.0), "{k:?}");
        // Uniform stretch along x: the legs along x carries it; the energy is near the membrane's.
        let energy = |eps: [f64; 3]| {
            let edges = [p[1] - p[0], p[2] - p[1], p[0] - p[2]];
            edges
                .iter()
                .zip(&k)
                .map(|(d, k)| {
                    let c = d.normalize();
                    let strain = c.x * c.x * eps[0] + c.y * c.y * eps[1] + 2.0 * c.x * c.y * eps[2];
                    0.5 * k * d.length_squared() * strain * strain
                })
                .sum::<f64>()
        };
        let membrane = 0.5 * 0.5 * 6.0 / (1.0 - POISSON * POISSON);
        let e = energy([1.0, 0.0, 0.0]);
        assert!((e / membrane - 1.0).abs() < 0.35, "{e} against {membrane}");
    }
}
