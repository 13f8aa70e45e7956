//! Tensor helpers: best-fit velocity gradient (docs/physics.md §5 "Strain rate") and stress components.
//!
//! Conventions: glam matrices are column-major, `m.col(j)[i]` is the component (i, j).
//! `outer(a, b)` is a ⊗ b with (a ⊗ b)_ij = a_i b_j.

use glam::{DMat3, DVec2, DVec3};

/// Fewest balls for which a strain rate is reported (docs/physics.md §5: unreliable with ≤ 4 balls).
pub const MIN_BALLS_FOR_STRAIN_RATE: usize = 5;
/// Largest accepted condition number of the position moment matrix Σ x̃ ⊗ x̃ (docs/physics.md §5).
pub const MAX_CONDITION_NUMBER: f64 = 1e8;

/// a ⊗ b.
#[inline]
pub fn outer(a: DVec3, b: DVec3) -> DMat3 {
    DMat3::from_cols(a * b.x, a * b.y, a * b.z)
}

/// ½ (m + mᵀ).
#[inline]
pub fn symmetric_part(m: DMat3) -> DMat3 {
    (m + m.transpose()) * 0.5
}

/// Eigenvalues of a symmetric 3×3 matrix, descending (closed-form trigonometric method).
/// Only the symmetric part of `m` is read (upper triangle mirrored).
pub fn symmetric_eigenvalues(m: DMat3) -> [f64; 3] {
    let a = |i: usize, j: usize| m.col(j)[i];
    let (a00, a11, a22) = (a(0, 0), a(1, 1), a(2, 2));
    let (a01, a02, a12) = (a(0, 1), a(0, 2), a(1, 2));
    let p1 = a01 * a01 + a02 * a02 + a12 * a12;
    let q = (a00 + a11 + a22) / 3.0;
    let p2 = (a00 - q).powi(2) + (a11 - q).powi(2) + (a22 - q).powi(2) + 2.0 * p1;
    if p2 == 0.0 {
        return [q, q, q];
    }
    if p1 == 0.0 {
        let mut d = [a00, a11, a22];
        d.sort_by(|x, y| y.total_cmp(x));
        return d;
    }
    let p = (p2 / 6.0).sqrt();
    let b = (DMat3::from_cols(
        DVec3::new(a00, a01, a02),
        DVec3::new(a01, a11, a12),
        DVec3::new(a02, a12, a22),
    ) - DMat3::from_diagonal(DVec3::splat(q)))
        * (1.0 / p);
    let r = (0.5 * b.determinant()).clamp(-1.0, 1.0);
    let phi = r.acos() / 3.0;
    let e1 = q + 2.0 * p * phi.cos();
    let e3 = q + 2.0 * p * (phi + 2.0 * std::f64::consts::PI / 3.0).cos();
    [e1, 3.0 * q - e1 - e3, e3]
}

/// Best-fit velocity gradient L minimising Σ |ṽ − L x̃|² over `n` balls whose position and
/// velocity `get(k)` returns, k = 0..n in a fixed order (docs/physics.md §5):
/// `L = (Σ ṽ ⊗ x̃)(Σ x̃ ⊗ x̃)⁻¹`, with x̃, ṽ relative to the means.
///
/// `None` ("invalid") when n < 5 or the moment matrix has condition number > 1e8 (coplanar or
/// collinear balls). Keeping the previous value is the caller's business.
pub fn best_fit_velocity_gradient(
    n: usize,
    get: impl Fn(usize) -> (DVec3, DVec3),
) -> Option<DMat3> {
    if n < MIN_BALLS_FOR_STRAIN_RATE {
        return None;
    }
    let (mut xs, mut vs) = (DVec3::ZERO, DVec3::ZERO);
    for k in 0..n {
        let (x, v) = get(k);
        xs += x;
        vs += v;
    }
    let inv_n = 1.0 / n as f64;
    let (xm, vm) = (xs * inv_n, vs * inv_n);
    let (mut vx, mut xx) = (DMat3::ZERO, DMat3::ZERO);
    for k in 0..n {
        let (x, v) = get(k);
        let (xt, vt) = (x - xm, v - vm);
        vx += outer(vt, xt);
        xx += outer(xt, xt);
    }
    let ev = symmetric_eigenvalues(xx);
    // NaN sums (non-finite input) also land here.
    if ev[2].is_nan() || ev[2] <= 0.0 || ev[0] > MAX_CONDITION_NUMBER * ev[2] {
        return None;
    }
    Some(vx * xx.inverse())
}

/// Volumetric strain rate ε̇_v = tr(L) (dilation positive, docs/physics.md §5 and Eq. 14).
#[inline]
pub fn volumetric_strain_rate(l: DMat3) -> f64 {
    l.x_axis.x + l.y_axis.y + l.z_axis.z
}

/// Rate of deformation ε̇ = ½ (L + Lᵀ).
#[inline]
pub fn strain_rate_tensor(l: DMat3) -> DMat3 {
    symmetric_part(l)
}

/// Compression-positive stress σ_comp = −σ (docs/physics.md §5; the measured σ is tension positive).
#[inline]
pub fn compression_positive(sigma: DMat3) -> DMat3 {
    -sigma
}

/// Stress components in the cylindrical frame of a vertical (z) axis.
#[derive(Clone, Copy, Debug, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct CylindricalStress {
    /// e_r · σ e_r
    pub rr: f64,
    /// e_θ · σ e_θ
    pub tt: f64,
    /// e_z · σ e_z
    pub zz: f64,
    /// e_r · σ e_θ (of the symmetric part)
    pub rt: f64,
}

/// σ_rr, σ_θθ, σ_zz, σ_rθ of `sigma` at `point`, about the vertical axis through `axis`
/// (x, y), as the borehole rings need. Same sign convention as `sigma`. `None` on the axis,
/// where e_r is undefined.
pub fn cylindrical_components(
    sigma: DMat3,
    point: DVec3,
    axis: DVec2,
) -> Option<CylindricalStress> {
    let d = DVec2::new(point.x, point.y) - axis;
    let len = d.length();
    if len.is_nan() || len == 0.0 {
        return None;
    }
    let er = DVec3::new(d.x / len, d.y / len, 0.0);
    let et = DVec3::new(-er.y, er.x, 0.0);
    let s = symmetric_part(sigma);
    Some(CylindricalStress {
        rr: er.dot(s * er),
        tt: et.dot(s * et),
        zz: s.z_axis.z,
        rt: er.dot(s * et),
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn eigenvalues_of_rotated_diagonal() {
        let r = DMat3::from_axis_angle(DVec3::new(1.0, 2.0, -0.5).normalize(), 0.83);
        let m = r * DMat3::from_diagonal(DVec3::new(3.0, -1.0, 0.25)) * r.transpose();
        let e = symmetric_eigenvalues(m);
        for (a, b) in e.iter().zip([3.0, 0.25, -1.0]) {
            assert!((a - b).abs() < 1e-13, "{e:?}");
        }
        assert_eq!(symmetric_eigenvalues(DMat3::IDENTITY * 2.0), [2.0; 3]);
    }

    #[test]
    fn coplanar_is_invalid() {
        let pts: Vec<DVec3> = (0..10)
            .map(|k| DVec3::new(k as f64, (k * k) as f64 * 0.1, 0.0))
            .collect();
        assert!(best_fit_velocity_gradient(pts.len(), |k| (pts[k], DVec3::ZERO)).is_none());
    }

    #[test]
    fn cylindrical_rotation_of_known_tensor() {
        // σ = diag(sx, sy, sz) + τ (e_x e_y + e_y e_x); at angle θ:
        // σ_rr = sx c² + sy s² + 2τ s c, σ_θθ = sx s² + sy c² − 2τ s c,
        // σ_rθ = (sy − sx) s c + τ (c² − s²).
        let (sx, sy, sz, tau) = (-3.0, -1.0, -2.0, 0.4);
        let mut sigma = DMat3::from_diagonal(DVec3::new(sx, sy, sz));
        sigma.y_axis.x = tau;
        sigma.x_axis.y = tau;
        let axis = DVec2::new(0.3, -0.2);
        for th in [0.0, 0.4, 1.3, 2.9, -2.0] {
            let (s, c) = f64::sin_cos(th);
            let p = DVec3::new(axis.x + 2.0 * c, axis.y + 2.0 * s, 7.0);
            let cs = cylindrical_components(sigma, p, axis).unwrap();
            assert!((cs.rr - (sx * c * c + sy * s * s + 2.0 * tau * s * c)).abs() < 1e-14);
            assert!((cs.tt - (sx * s * s + sy * c * c - 2.0 * tau * s * c)).abs() < 1e-14);
            assert!((cs.rt - ((sy - sx) * s * c + tau * (c * c - s * s))).abs() < 1e-14);
            assert_eq!(cs.zz, sz);
        }
        assert!(cylindrical_components(sigma, DVec3::new(0.3, -0.2, 1.0), axis).is_none());
        assert_eq!(compression_positive(sigma).x_axis.x, 3.0);
    }
}
