//! Laboratory figures in the style of `output::plot` (same embedded font, colours and the
//! [`Figure`] trait that writes PNG and SVG atomically).

use plotters::coord::Shift;
use plotters::prelude::*;

use super::{EnvelopeResult, TestResult};
use crate::output::plot::{Figure, SHEAR_COLOUR, TENSION_COLOUR};

const FAMILY: &str = "sans-serif";

fn font(size: u32) -> TextStyle<'static> {
    (FAMILY, size).into_font().into()
}

fn err<E: std::fmt::Display>(e: E) -> String {
    e.to_string()
}

fn span(v: impl Iterator<Item = f64>, pad: f64) -> (f64, f64) {
    let (mut lo, mut hi) = (f64::INFINITY, f64::NEG_INFINITY);
    for x in v.filter(|x| x.is_finite()) {
        lo = lo.min(x);
        hi = hi.max(x);
    }
    if !lo.is_finite() {
        return (0.0, 1.0);
    }
    if hi - lo < 1e-12 {
        hi = lo + 1.0;
    }
    let d = pad * (hi - lo);
    (lo - d, hi + d)
}

/// Stress–strain curve of one test: deviator stress, volumetric strain and broken bonds
/// against axial strain, with the peak and the E50 secant marked.
#[derive(Debug, Clone)]
pub struct CurveFigure<'a> {
    pub result: &'a TestResult,
    pub title: String,
}

type Pt = (f64, f64);

#[allow(clippy::too_many_arguments)]
fn panel<DB: DrawingBackend>(
    area: &DrawingArea<DB, Shift>,
    x: (f64, f64),
    series: &[(Vec<Pt>, RGBColor, &str)],
    y_desc: &str,
    x_desc: &str,
    extra: Option<(Vec<Pt>, RGBColor, String)>,
) -> Result<(), String> {
    let y = span(
        series
            .iter()
            .flat_map(|s| s.0.iter().map(|p| p.1))
            .chain([0.0]),
        0.08,
    );
    let mut chart = ChartBuilder::on(area)
        .margin(10)
        .margin_right(30)
        .x_label_area_size(45)
        .y_label_area_size(80)
        .build_cartesian_2d(x.0..x.1, y.0..y.1)
        .map_err(err)?;
    chart
        .configure_mesh()
        .x_desc(x_desc)
        .y_desc(y_desc)
        .axis_desc_style(font(20))
        .label_style(font(16))
        .light_line_style(RGBColor(235, 235, 235))
        .draw()
        .map_err(err)?;
    for (pts, colour, name) in series {
        let c = *colour;
        chart
            .draw_series(LineSeries::new(pts.clone(), c.stroke_width(2)))
            .map_err(err)?
            .label(*name)
            .legend(move |(px, py)| PathElement::new([(px, py), (px + 20, py)], c.stroke_width(2)));
    }
    if let Some((pts, c, name)) = extra {
        chart
            .draw_series(DashedLineSeries::new(pts, 6, 4, c.stroke_width(2)))
            .map_err(err)?
            .label(name)
            .legend(move |(px, py)| PathElement::new([(px, py), (px + 20, py)], c.stroke_width(2)));
    }
    chart
        .configure_series_labels()
        .position(SeriesLabelPosition::UpperLeft)
        .label_font(font(16))
        .background_style(WHITE.mix(0.85))
        .border_style(BLACK)
        .draw()
        .map_err(err)?;
    Ok(())
}

impl Figure for CurveFigure<'_> {
    fn size(&self) -> (u32, u32) {
        (1000, 1200)
    }
    fn draw<DB: DrawingBackend>(&self, root: &DrawingArea<DB, Shift>) -> Result<(), String> {
        let area = root.titled(&self.title, font(26)).map_err(err)?;
        let parts = area.split_evenly((3, 1));
        let t = self.result;
        let c = &t.curve;
        let x = span(c.iter().map(|p| 100.0 * p.axial_strain), 0.02);
        let ea = |f: &dyn Fn(&super::Sample) -> f64| -> Vec<Pt> {
            c.iter().map(|p| (100.0 * p.axial_strain, f(p))).collect()
        };
        let xd = "axial strain εa (%)";
        let e50 = if t.youngs_modulus_gpa.is_finite() && t.youngs_modulus_gpa > 0.0 {
            let d0 = c.first().map_or(0.0, |p| p.deviator() / 1e6);
            let e = t.youngs_modulus_gpa * 1e3; // MPa per unit strain
            let e_end = (t.peak_deviator_mpa - d0) / e * 100.0 + c[0].axial_strain * 100.0;
            Some((
                vec![
                    (100.0 * c[0].axial_strain, d0),
                    (e_end, t.peak_deviator_mpa),
                ],
                RGBColor(120, 120, 120),
                format!(
                    "E50 = {:.2} GPa, ν = {:.3}",
                    t.youngs_modulus_gpa, t.poisson_ratio
                ),
            ))
        } else {
            None
        };
        let peak = format!(
            "σ1 − σ3 (σ3 = {:.1} MPa; peak σ1 {:.2} MPa)",
            t.confining_mpa, t.peak_stress_mpa
        );
        panel(
            &parts[0],
            x,
            &[(ea(&|p| p.deviator() / 1e6), BLACK, peak.as_str())],
            "deviator stress (MPa)",
            xd,
            e50,
        )?;
        panel(
            &parts[1],
            x,
            &[
                (
                    ea(&|p| 100.0 * p.volumetric_strain),
                    BLACK,
                    "εv (compaction +)",
                ),
                (ea(&|p| 100.0 * p.radial_strain), SHEAR_COLOUR, "εr"),
            ],
            "strain (%)",
            xd,
            None,
        )?;
        panel(
            &parts[2],
            x,
            &[
                (
                    ea(&|p| p.broken_tension as f64),
                    TENSION_COLOUR,
                    "broken in tension",
                ),
                (
                    ea(&|p| p.broken_shear as f64),
                    SHEAR_COLOUR,
                    "broken in shear",
                ),
            ],
            "broken bonds",
            xd,
            None,
        )?;
        Ok(())
    }
}

/// Mohr circles at the peaks and the fitted Mohr–Coulomb envelope τ = c + σ tan φ.
#[derive(Debug, Clone)]
pub struct MohrFigure<'a> {
    pub envelope: &'a EnvelopeResult,
    pub title: String,
    /// A reference envelope (c MPa, φ°, label), e.g. the paper's Table 1.
    pub reference: Option<(f64, f64, String)>,
}

impl Figure for MohrFigure<'_> {
    fn size(&self) -> (u32, u32) {
        (1100, 700)
    }
    fn draw<DB: DrawingBackend>(&self, root: &DrawingArea<DB, Shift>) -> Result<(), String> {
        let area = root.titled(&self.title, font(26)).map_err(err)?;
        let pts = self.envelope.points();
        let smax = pts.iter().map(|p| p.1).fold(1.0, f64::max) * 1.05;
        let smin = pts.iter().map(|p| p.0).fold(0.0, f64::min).min(0.0);
        let tmax = 0.6 * (smax - smin);
        let mut chart = ChartBuilder::on(&area)
            .margin(15)
            .margin_right(30)
            .x_label_area_size(50)
            .y_label_area_size(80)
            .build_cartesian_2d(smin..smax, 0.0..tmax)
            .map_err(err)?;
        chart
            .configure_mesh()
            .x_desc("normal stress σ (MPa, compression +)")
            .y_desc("shear stress τ (MPa)")
            .axis_desc_style(font(20))
            .label_style(font(16))
            .light_line_style(RGBColor(235, 235, 235))
            .draw()
            .map_err(err)?;
        for (k, &(s3, s1)) in pts.iter().enumerate() {
            let (c, r) = (0.5 * (s1 + s3), 0.5 * (s1 - s3));
            let circle: Vec<Pt> = (0..=180)
                .map(|i| {
                    let a = std::f64::consts::PI * i as f64 / 180.0;
                    (c + r * a.cos(), r * a.sin())
                })
                .collect();
            let s = chart
                .draw_series(LineSeries::new(circle, SHEAR_COLOUR.stroke_width(2)))
                .map_err(err)?;
            if k == 0 {
                s.label("Mohr circles at peak (DEM)").legend(|(px, py)| {
                    PathElement::new([(px, py), (px + 20, py)], SHEAR_COLOUR.stroke_width(2))
                });
            }
        }
        let line = |c: f64, phi: f64| -> Vec<Pt> {
            let t = phi.to_radians().tan();
            vec![(smin, c + t * smin), (smax, c + t * smax)]
        };
        if let Some(f) = &self.envelope.fit {
            chart
                .draw_series(LineSeries::new(
                    line(f.cohesion_mpa, f.friction_angle_deg),
                    TENSION_COLOUR.stroke_width(2),
                ))
                .map_err(err)?
                .label(format!(
                    "fit: c = {:.2} MPa, φ = {:.1}°, C0 = {:.2} MPa",
                    f.cohesion_mpa, f.friction_angle_deg, f.c0_mpa
                ))
                .legend(|(px, py)| {
                    PathElement::new([(px, py), (px + 20, py)], TENSION_COLOUR.stroke_width(2))
                });
        }
        if let Some((c, phi, name)) = &self.reference {
            let grey = RGBColor(90, 90, 90);
            chart
                .draw_series(DashedLineSeries::new(
                    line(*c, *phi),
                    8,
                    5,
                    grey.stroke_width(2),
                ))
                .map_err(err)?
                .label(name.clone())
                .legend(move |(px, py)| {
                    PathElement::new([(px, py), (px + 20, py)], grey.stroke_width(2))
                });
        }
        chart
            .configure_series_labels()
            .position(SeriesLabelPosition::UpperLeft)
            .label_font(font(16))
            .background_style(WHITE.mix(0.85))
            .border_style(BLACK)
            .draw()
            .map_err(err)?;
        Ok(())
    }
}
