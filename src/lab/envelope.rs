//! Failure envelope: compression tests at several confinements on one packing, and the
//! Mohr–Coulomb fit `σ1 = C0 + N σ3` (paper Eq. 17's form; `analytical::MohrCoulomb`).

use serde::{Deserialize, Serialize};

use super::{compression_test_on, prepare, LabError, Prepared, TestParams, TestResult};
use crate::analytical::MohrCoulomb;

/// Least-squares Mohr–Coulomb line through (σ3, σ1) peak points.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct MohrFit {
    /// Intercept C0 (MPa): the fitted UCS.
    pub c0_mpa: f64,
    /// Slope N = (1 + sin φ)/(1 − sin φ).
    pub n: f64,
    /// Cohesion c = C0 / (2 √N) (MPa).
    pub cohesion_mpa: f64,
    /// Friction angle φ = asin((N − 1)/(N + 1)) (degrees).
    pub friction_angle_deg: f64,
    /// Coefficient of determination of the line.
    pub r2: f64,
}

impl MohrFit {
    pub fn criterion(&self) -> MohrCoulomb {
        MohrCoulomb {
            cohesion: self.cohesion_mpa * 1e6,
            friction_angle: self.friction_angle_deg.to_radians(),
        }
    }
}

/// Fits `σ1 = C0 + N σ3` by ordinary least squares on (σ3, σ1) pairs (any unit; c comes
/// out in that unit). `None` with fewer than two distinct σ3 or a slope N ≤ 1 (φ ≤ 0, no
/// Mohr–Coulomb material).
pub fn fit_mohr_coulomb(points: &[(f64, f64)]) -> Option<MohrFit> {
    let k = points.len() as f64;
    if points.len() < 2 {
        return None;
    }
    let mx = points.iter().map(|p| p.0).sum::<f64>() / k;
    let my = points.iter().map(|p| p.1).sum::<f64>() / k;
    let sxx: f64 = points.iter().map(|p| (p.0 - mx).powi(2)).sum();
    let sxy: f64 = points.iter().map(|p| (p.0 - mx) * (p.1 - my)).sum();
    let syy: f64 = points.iter().map(|p| (p.1 - my).powi(2)).sum();
    if sxx <= 0.0 {
        return None;
    }
    let n = sxy / sxx;
    let c0 = my - n * mx;
    if n <= 1.0 {
        return None;
    }
    let r2 = if syy > 0.0 {
        sxy * sxy / (sxx * syy)
    } else {
        1.0
    };
    Some(MohrFit {
        c0_mpa: c0,
        n,
        cohesion_mpa: c0 / (2.0 * n.sqrt()),
        friction_angle_deg: ((n - 1.0) / (n + 1.0)).asin().to_degrees(),
        r2,
    })
}

/// Tests at each confinement and their fit.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct EnvelopeResult {
    pub tests: Vec<TestResult>,
    /// The commit of the build that ran the tests ([`crate::BUILD`]).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub build: Option<String>,
    /// `None` when the points admit no Mohr–Coulomb line.
    pub fit: Option<MohrFit>,
}

impl EnvelopeResult {
    /// (σ3 measured at the peak, σ1 at the peak) in MPa.
    pub fn points(&self) -> Vec<(f64, f64)> {
        self.tests
            .iter()
            .map(|t| (t.lateral_stress_at_peak_mpa, t.peak_stress_mpa))
            .collect()
    }
}

/// Prepares one packing and runs [`envelope_on`].
pub fn envelope(base: &TestParams, confinements: &[f64]) -> Result<EnvelopeResult, LabError> {
    let prep = prepare(&base.specimen)?;
    envelope_on(&prep, base, confinements)
}

/// One test per confinement σ3 (Pa) on copies of `prep`, then the fit on (σ3 measured at
/// the peak, σ1 peak).
pub fn envelope_on(
    prep: &Prepared,
    base: &TestParams,
    confinements: &[f64],
) -> Result<EnvelopeResult, LabError> {
    let mut tests = Vec::with_capacity(confinements.len());
    for &s3 in confinements {
        let p = TestParams {
            confining: s3,
            ..*base
        };
        tests.push(compression_test_on(prep, &p)?);
    }
    let mut r = EnvelopeResult {
        tests,
        build: Some(crate::BUILD.into()),
        fit: None,
    };
    r.fit = fit_mohr_coulomb(&r.points());
    Ok(r)
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Points generated from c = 4.3 MPa, φ = 46.5° give them back.
    #[test]
    fn fit_recovers_table1() {
        let mc = MohrCoulomb {
            cohesion: 4.3,
            friction_angle: 46.5f64.to_radians(),
        };
        let pts: Vec<(f64, f64)> = [0.0, 5.0, 10.0, 20.0]
            .iter()
            .map(|&s3| (s3, mc.ucs() + mc.n() * s3))
            .collect();
        let f = fit_mohr_coulomb(&pts).unwrap();
        assert!((f.cohesion_mpa - 4.3).abs() < 1e-9);
        assert!((f.friction_angle_deg - 46.5).abs() < 1e-9);
        assert!((f.r2 - 1.0).abs() < 1e-12);
        assert!(fit_mohr_coulomb(&pts[..1]).is_none());
    }
}
