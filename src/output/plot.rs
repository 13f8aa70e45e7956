//! Figures, PNG and SVG, drawn with `plotters`:
//!
//! * [`SandFigure`]: cumulative produced sand and the sanding rate against time, with the
//!   load steps marked (paper Fig. 16–19);
//! * [`BreakSectionFigure`]: a horizontal section of the broken bonds, tension red and shear
//!   blue, with the hole and the σ_H direction (paper Fig. 14, 20);
//! * [`GridMapFigure`]: one z layer of the flow grid, blocks coloured by pressure,
//!   permeability or porosity, with a colour bar (docs/physics.md §6.2);
//! * [`RingFigure`]: σr and σθ against radius from the rings of measurement spheres, with
//!   the Risnes curves when given (paper §3.1, Fig. 15; docs/physics.md §7.1).
//!
//! Each figure is drawn twice from one generic routine: into an RGB buffer encoded by the
//! `png` crate, and into an SVG string; both files are written atomically. Text uses the
//! DejaVu Sans font compiled into the binary (via `ab_glyph`), so no system font or
//! fontconfig is needed.

use std::path::{Path, PathBuf};
use std::sync::Once;

use plotters::coord::Shift;
use plotters::prelude::*;
use plotters::style::FontStyle;

use super::breakout::HoleFrame;
use super::{write_file, BreakPoint, GridFrame, OutputError, RingProfile, SeriesRow};
use crate::dem::bond::BreakMode;
use crate::units::MM;

static FONT: &[u8] = include_bytes!("../../assets/fonts/DejaVuSans.ttf");
const FAMILY: &str = "sans-serif";

fn register_font() {
    static ONCE: Once = Once::new();
    ONCE.call_once(|| {
        // The embedded font is a valid TTF; a failure here would be a build defect.
        plotters::style::register_font(FAMILY, FontStyle::Normal, FONT)
            .unwrap_or_else(|_| panic!("embedded DejaVu Sans did not load"));
    });
}

/// Paper colours (Fig. 14): bonds failed in tension red, in shear blue.
pub const TENSION_COLOUR: RGBColor = RGBColor(214, 39, 40);
/// See [`TENSION_COLOUR`].
pub const SHEAR_COLOUR: RGBColor = RGBColor(31, 87, 200);
/// Crack maps with [`BreakPhases`]: bonds broken while the specimen was prepared (generated,
/// compacted, loaded) light grey, while it was drilled and settled before the flow orange;
/// those of the flow keep the paper's tension red and shear blue.
pub const PREPARATION_COLOUR: RGBColor = RGBColor(175, 175, 175);
/// See [`PREPARATION_COLOUR`].
pub const DRILLING_COLOUR: RGBColor = RGBColor(240, 150, 20);

/// When the phases of a run began (simulated time, s), to tell their breaks apart on a
/// crack map: a break before `drill_start_s` is from preparation, one from then until
/// `flow_start_s` from drilling (and the settling after it), one after from the flow.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct BreakPhases {
    pub drill_start_s: f64,
    pub flow_start_s: f64,
}

const CAPTION: u32 = 30;
const LABEL: u32 = 22;
const TICK: u32 = 18;
const LEGEND: u32 = 18;

type DrawResult = Result<(), String>;

fn err<E: std::fmt::Display>(e: E) -> String {
    e.to_string()
}

/// A figure that can be drawn on any plotters backend.
pub trait Figure {
    /// Pixel size (PNG) and user-unit size (SVG) of the figure.
    fn size(&self) -> (u32, u32);
    /// Draws the figure on `root`.
    fn draw<DB: DrawingBackend>(&self, root: &DrawingArea<DB, Shift>) -> DrawResult;

    /// Draws the figure into `STEM.png` and `STEM.svg` and returns both paths.
    fn save(&self, stem: &Path) -> Result<[PathBuf; 2], OutputError> {
        register_font();
        let (w, h) = self.size();
        let png_path = stem.with_extension("png");
        let svg_path = stem.with_extension("svg");
        let fail = |path: &Path, message: String| OutputError::Plot {
            path: path.display().to_string(),
            message,
        };

        let mut rgb = vec![255u8; (w * h * 3) as usize];
        {
            let root = BitMapBackend::with_buffer(&mut rgb, (w, h)).into_drawing_area();
            root.fill(&WHITE).map_err(|e| fail(&png_path, err(e)))?;
            self.draw(&root).map_err(|m| fail(&png_path, m))?;
            root.present().map_err(|e| fail(&png_path, err(e)))?;
        }
        let mut png_bytes = Vec::new();
        {
            let mut enc = png::Encoder::new(&mut png_bytes, w, h);
            enc.set_color(png::ColorType::Rgb);
            enc.set_depth(png::BitDepth::Eight);
            let mut wr = enc.write_header().map_err(|e| fail(&png_path, err(e)))?;
            wr.write_image_data(&rgb)
                .map_err(|e| fail(&png_path, err(e)))?;
        }
        write_file(&png_path, &png_bytes)?;

        let mut svg = String::new();
        {
            let root = SVGBackend::with_string(&mut svg, (w, h)).into_drawing_area();
            root.fill(&WHITE).map_err(|e| fail(&svg_path, err(e)))?;
            self.draw(&root).map_err(|m| fail(&svg_path, m))?;
            root.present().map_err(|e| fail(&svg_path, err(e)))?;
        }
        write_file(&svg_path, svg.as_bytes())?;
        Ok([png_path, svg_path])
    }
}

fn font(size: u32) -> TextStyle<'static> {
    (FAMILY, size).into_font().into()
}

/// A chart with f64 axes on any backend.
type Chart<'a, DB> = ChartContext<
    'a,
    DB,
    Cartesian2d<plotters::coord::types::RangedCoordf64, plotters::coord::types::RangedCoordf64>,
>;

/// The mesh of the line and map figures: axis titles, the figures' fonts and a light grid
/// of colour `grid`.
fn mesh<'a, DB: DrawingBackend + 'a>(
    chart: &mut Chart<'a, DB>,
    x: &str,
    y: &str,
    grid: RGBColor,
) -> DrawResult {
    chart
        .configure_mesh()
        .x_desc(x)
        .y_desc(y)
        .axis_desc_style(font(LABEL))
        .label_style(font(TICK))
        .light_line_style(grid)
        .draw()
        .map_err(err)
}

/// Draws a labelled 2-px line into `chart` (its legend entry a short segment).
fn labelled_line<'a, DB: DrawingBackend + 'a>(
    chart: &mut Chart<'a, DB>,
    points: impl IntoIterator<Item = (f64, f64)>,
    colour: RGBColor,
    label: String,
) -> DrawResult {
    chart
        .draw_series(LineSeries::new(points, colour.stroke_width(2)))
        .map_err(err)?
        .label(label)
        .legend(move |(x, yy)| PathElement::new([(x, yy), (x + 20, yy)], colour.stroke_width(2)));
    Ok(())
}

/// The legend box of the figures' line charts, upper left.
fn legend_box<'a, DB: DrawingBackend + 'a>(chart: &mut Chart<'a, DB>) -> DrawResult {
    chart
        .configure_series_labels()
        .position(SeriesLabelPosition::UpperLeft)
        .label_font(font(LEGEND))
        .background_style(WHITE.mix(0.85))
        .border_style(BLACK)
        .draw()
        .map_err(err)
}

/// (min, max) of finite values, widened when degenerate so that an axis can be drawn.
fn range(values: impl Iterator<Item = f64>) -> (f64, f64) {
    let (mut lo, mut hi) = (f64::INFINITY, f64::NEG_INFINITY);
    for v in values.filter(|v| v.is_finite()) {
        lo = lo.min(v);
        hi = hi.max(v);
    }
    if !lo.is_finite() {
        return (0.0, 1.0);
    }
    if hi - lo <= 1e-12 * lo.abs().max(hi.abs()).max(1e-300) {
        if lo == 0.0 {
            return (0.0, 1.0);
        }
        let d = 0.05 * lo.abs();
        return (lo - d, hi + d);
    }
    (lo, hi)
}

fn pad((lo, hi): (f64, f64), frac: f64) -> (f64, f64) {
    let d = (hi - lo) * frac;
    (lo - d, hi + d)
}

// ---------------------------------------------------------------- sand production

/// The first time of each load step after the first: where the figures mark a boundary.
pub fn load_step_boundaries(series: &[SeriesRow]) -> Vec<(f64, u32)> {
    series
        .windows(2)
        .filter(|w| w[1].load_step != w[0].load_step)
        .map(|w| (w[1].time_s, w[1].load_step))
        .collect()
}

/// Sanding rate per row (g/s): the series' own column where finite, else the backward
/// difference of the cumulative mass (0 for the first row).
pub fn sanding_rate(series: &[SeriesRow]) -> Vec<f64> {
    (0..series.len())
        .map(|i| {
            let r = series[i].sanding_rate_g_s;
            if r.is_finite() {
                r
            } else if i == 0 {
                0.0
            } else {
                let dt = series[i].time_s - series[i - 1].time_s;
                if dt > 0.0 {
                    (series[i].produced_mass_g - series[i - 1].produced_mass_g) / dt
                } else {
                    0.0
                }
            }
        })
        .collect()
}

/// Cumulative produced sand (g) and sanding rate (g/s) against time (s), two panels sharing
/// the time axis, as in the paper's Fig. 16–19.
#[derive(Debug, Clone)]
pub struct SandFigure<'a> {
    /// Rows of `series.csv`.
    pub series: &'a [SeriesRow],
    /// Load-step boundaries (time, new step) to mark, e.g. [`load_step_boundaries`].
    pub load_steps: Vec<(f64, u32)>,
    /// Figure title.
    pub title: String,
}

impl Figure for SandFigure<'_> {
    fn size(&self) -> (u32, u32) {
        (1000, 800)
    }
    fn draw<DB: DrawingBackend>(&self, root: &DrawingArea<DB, Shift>) -> DrawResult {
        let area = root.titled(&self.title, font(CAPTION)).map_err(err)?;
        let (top, bottom) = area.split_vertically(area.dim_in_pixel().1 / 2);
        let t = range(self.series.iter().map(|r| r.time_s));
        let mass: Vec<(f64, f64)> = self
            .series
            .iter()
            .map(|r| (r.time_s, r.produced_mass_g))
            .collect();
        let rate: Vec<(f64, f64)> = self
            .series
            .iter()
            .zip(sanding_rate(self.series))
            .map(|(r, q)| (r.time_s, q))
            .collect();
        let panels = [
            (
                &top,
                &mass,
                "cumulative produced sand (g)",
                "produced sand",
                BLACK,
            ),
            (
                &bottom,
                &rate,
                "sanding rate (g/s)",
                "sanding rate",
                RGBColor(200, 90, 0),
            ),
        ];
        for (n, (panel, data, ylabel, name, colour)) in panels.into_iter().enumerate() {
            let (lo, hi) = range(data.iter().map(|p| p.1).chain([0.0]));
            let y = pad((lo, hi), 0.05);
            let mut chart = time_chart(panel, t, y)?;
            mesh(&mut chart, "time (s)", ylabel, RGBColor(235, 235, 235))?;
            let grey = RGBColor(120, 120, 120);
            for (i, (ts, step)) in self.load_steps.iter().enumerate() {
                let s = chart
                    .draw_series(DashedLineSeries::new(
                        [(*ts, y.0), (*ts, y.1)],
                        6,
                        4,
                        grey.stroke_width(1),
                    ))
                    .map_err(err)?;
                if i == 0 && n == 0 {
                    s.label("load-step boundary").legend(move |(x, yy)| {
                        PathElement::new([(x, yy), (x + 20, yy)], grey.stroke_width(1))
                    });
                }
                // At most about ten labels, so that long schedules stay legible.
                let stride = self.load_steps.len().div_ceil(10).max(1);
                if n == 0 && i % stride == 0 {
                    chart
                        .draw_series([Text::new(
                            format!(" step {step}"),
                            (*ts, y.1),
                            font(16).color(&grey),
                        )])
                        .map_err(err)?;
                }
            }
            labelled_line(&mut chart, data.iter().copied(), colour, name.into())?;
            legend_box(&mut chart)?;
        }
        Ok(())
    }
}

// ---------------------------------------------------------------- sweep

/// Cumulative produced sand (g) against flow time (s) for the runs of a sweep, one curve
/// per value, as in the paper's Fig. 12 (DEM steps per iteration), Fig. 13 (sanded-zone
/// permeability) and Fig. 17 (outer pressure). Time starts at each run's first flow
/// iteration's start, so runs with different time steps line up.
#[derive(Debug, Clone)]
pub struct SweepSandFigure {
    /// (legend label, [(flow time s, produced mass g)]) per run.
    pub runs: Vec<(String, Vec<(f64, f64)>)>,
    /// Figure title.
    pub title: String,
}

/// Ten distinguishable line colours (Tableau 10).
const LINE_COLOURS: [RGBColor; 10] = [
    RGBColor(31, 119, 180),
    RGBColor(255, 127, 14),
    RGBColor(44, 160, 44),
    RGBColor(214, 39, 40),
    RGBColor(148, 103, 189),
    RGBColor(140, 86, 75),
    RGBColor(227, 119, 194),
    RGBColor(127, 127, 127),
    RGBColor(188, 189, 34),
    RGBColor(23, 190, 207),
];

/// The frame of the time-series figures: time `t` on x, `y` on y, room for the labels.
fn time_chart<'a, DB: DrawingBackend + 'a>(
    area: &'a DrawingArea<DB, Shift>,
    t: (f64, f64),
    y: (f64, f64),
) -> Result<Chart<'a, DB>, String> {
    ChartBuilder::on(area)
        .margin(12)
        .margin_right(30)
        .x_label_area_size(50)
        .y_label_area_size(90)
        .build_cartesian_2d(t.0..t.1, y.0..y.1)
        .map_err(err)
}

/// The axes of a cumulative-sand figure: flow time against produced mass, from the origin
/// to the largest of `points` (flow time s, mass g).
fn sand_axes<'a, 'p, DB: DrawingBackend + 'a, I: Iterator<Item = &'p (f64, f64)>>(
    area: &'a DrawingArea<DB, Shift>,
    points: impl Fn() -> I,
) -> Result<Chart<'a, DB>, String> {
    let t = range(points().map(|p| p.0).chain([0.0]));
    let y = pad(range(points().map(|p| p.1).chain([0.0])), 0.05);
    let mut chart = time_chart(area, t, y)?;
    mesh(
        &mut chart,
        "flow time (s)",
        "cumulative produced sand (g)",
        RGBColor(235, 235, 235),
    )?;
    Ok(chart)
}

impl Figure for SweepSandFigure {
    fn size(&self) -> (u32, u32) {
        (1000, 650)
    }
    fn draw<DB: DrawingBackend>(&self, root: &DrawingArea<DB, Shift>) -> DrawResult {
        let area = root.titled(&self.title, font(CAPTION)).map_err(err)?;
        let mut chart = sand_axes(&area, || self.runs.iter().flat_map(|r| r.1.iter()))?;
        for (i, (label, data)) in self.runs.iter().enumerate() {
            let colour = LINE_COLOURS[i % LINE_COLOURS.len()];
            let points = std::iter::once((0.0, 0.0)).chain(data.iter().copied());
            labelled_line(&mut chart, points, colour, label.clone())?;
        }
        legend_box(&mut chart)
    }
}

/// One group of an [`EnsembleSandFigure`]: its legend label, one curve of (flow time s,
/// produced mass g) per seed, and the mean curve.
pub type EnsembleGroup = (String, Vec<Vec<(f64, f64)>>, Vec<(f64, f64)>);

/// Cumulative produced sand of a seed ensemble: for each group (a case, or one value of
/// its sweep) every seed's curve as a thin line and their mean as a thick one, in the
/// group's colour.
#[derive(Debug, Clone)]
pub struct EnsembleSandFigure {
    pub groups: Vec<EnsembleGroup>,
    /// Figure title.
    pub title: String,
}

impl Figure for EnsembleSandFigure {
    fn size(&self) -> (u32, u32) {
        (1000, 650)
    }
    fn draw<DB: DrawingBackend>(&self, root: &DrawingArea<DB, Shift>) -> DrawResult {
        let area = root.titled(&self.title, font(CAPTION)).map_err(err)?;
        let mut chart = sand_axes(&area, || {
            self.groups.iter().flat_map(|g| g.1.iter().flatten())
        })?;
        for (i, (label, seeds, mean)) in self.groups.iter().enumerate() {
            let colour = LINE_COLOURS[i % LINE_COLOURS.len()];
            for data in seeds {
                let points = std::iter::once((0.0, 0.0)).chain(data.iter().copied());
                chart
                    .draw_series(LineSeries::new(points, colour.mix(0.35).stroke_width(1)))
                    .map_err(err)?;
            }
            let label = format!("{label}: mean of {} seeds (thin: each seed)", seeds.len());
            let points = std::iter::once((0.0, 0.0)).chain(mean.iter().copied());
            chart
                .draw_series(LineSeries::new(points, colour.stroke_width(3)))
                .map_err(err)?
                .label(label)
                .legend(move |(x, yy)| {
                    PathElement::new([(x, yy), (x + 20, yy)], colour.stroke_width(3))
                });
        }
        legend_box(&mut chart)
    }
}

// ---------------------------------------------------------------- crack map

/// A horizontal section of the broken bonds in a z-slab (paper Fig. 14, 20): tension red,
/// shear blue, the hole circle, and the σ_H direction. Coordinates are relative to the hole
/// axis, in mm, with equal scales on both axes.
#[derive(Debug, Clone)]
pub struct BreakSectionFigure<'a> {
    /// Break points (all modes; removal events are not drawn).
    pub breaks: &'a [BreakPoint],
    /// Hole axis, radius and σ_H azimuth.
    pub hole: HoleFrame,
    /// Slab `[z_lo, z_hi]` (m): only breaks inside are drawn.
    pub z_range: (f64, f64),
    /// Half-width of the square view (mm).
    pub half_extent_mm: f64,
    /// When drilling and flow began: with them, preparation and drilling breaks get their
    /// own colours and only the flow's are drawn by mode; without, every break by mode.
    pub phases: Option<BreakPhases>,
    /// An analytical outline of the yielded zone to draw over the cracks: its name and its
    /// points (mm from the hole axis).
    pub outline: Option<Outline>,
    /// Figure title.
    pub title: String,
}

/// A closed curve drawn over a crack map, with its legend.
#[derive(Clone, Debug, PartialEq)]
pub struct Outline {
    pub name: String,
    /// (x, y) in mm from the hole axis.
    pub points: Vec<(f64, f64)>,
}

/// Pixel layout shared by the square maps: margins, label areas, plot side.
struct SquareLayout {
    margin: u32,
    xlab: u32,
    ylab: u32,
}

impl SquareLayout {
    const STD: SquareLayout = SquareLayout {
        margin: 15,
        xlab: 55,
        ylab: 70,
    };
    /// Side of the square plotting area that fits `(w, h)` pixels.
    fn side(&self, (w, h): (u32, u32)) -> u32 {
        (w - 2 * self.margin - self.ylab).min(h - 2 * self.margin - self.xlab)
    }
    /// The area of exactly the size that makes the plot square, at the top-left of `a`.
    fn fit<DB: DrawingBackend>(&self, a: &DrawingArea<DB, Shift>) -> DrawingArea<DB, Shift> {
        let s = self.side(a.dim_in_pixel());
        let (w, h) = (
            s + 2 * self.margin + self.ylab,
            s + 2 * self.margin + self.xlab,
        );
        let (l, _) = a.split_horizontally(w);
        let (t, _) = l.split_vertically(h);
        t
    }
}

impl Figure for BreakSectionFigure<'_> {
    fn size(&self) -> (u32, u32) {
        (860, 900)
    }
    fn draw<DB: DrawingBackend>(&self, root: &DrawingArea<DB, Shift>) -> DrawResult {
        let area = root.titled(&self.title, font(CAPTION)).map_err(err)?;
        let lay = SquareLayout::STD;
        let area = lay.fit(&area);
        let e = self.half_extent_mm;
        let mut chart = ChartBuilder::on(&area)
            .margin(lay.margin)
            .x_label_area_size(lay.xlab)
            .y_label_area_size(lay.ylab)
            .build_cartesian_2d(-e..e, -e..e)
            .map_err(err)?;
        mesh(
            &mut chart,
            "x from hole axis (mm)",
            "y from hole axis (mm)",
            RGBColor(240, 240, 240),
        )?;
        let h = &self.hole;
        let rel = |b: &BreakPoint| ((b.pos.x - h.center[0]) / MM, (b.pos.y - h.center[1]) / MM);
        let in_slab = |b: &&BreakPoint| b.pos.z >= self.z_range.0 && b.pos.z <= self.z_range.1;
        // One series per class, drawn oldest first so that the flow's cracks stay on top.
        type Class<'b> = (
            Box<dyn Fn(&BreakPoint) -> bool + 'b>,
            RGBColor,
            &'static str,
        );
        let by_mode = |mode: BreakMode, after: f64| -> Box<dyn Fn(&BreakPoint) -> bool> {
            Box::new(move |b: &BreakPoint| b.mode == mode && b.time >= after)
        };
        let classes: Vec<Class<'_>> = match self.phases {
            None => vec![
                (
                    by_mode(BreakMode::Shear, f64::NEG_INFINITY),
                    SHEAR_COLOUR,
                    "shear",
                ),
                (
                    by_mode(BreakMode::Tension, f64::NEG_INFINITY),
                    TENSION_COLOUR,
                    "tension",
                ),
            ],
            Some(p) => vec![
                (
                    Box::new(move |b: &BreakPoint| b.time < p.drill_start_s),
                    PREPARATION_COLOUR,
                    "preparation",
                ),
                (
                    Box::new(move |b: &BreakPoint| {
                        b.time >= p.drill_start_s && b.time < p.flow_start_s
                    }),
                    DRILLING_COLOUR,
                    "drilling",
                ),
                (
                    by_mode(BreakMode::Shear, p.flow_start_s),
                    SHEAR_COLOUR,
                    "flow, shear",
                ),
                (
                    by_mode(BreakMode::Tension, p.flow_start_s),
                    TENSION_COLOUR,
                    "flow, tension",
                ),
            ],
        };
        for (class, colour, name) in classes {
            let pts: Vec<(f64, f64)> = self
                .breaks
                .iter()
                .filter(in_slab)
                .filter(|b| class(b))
                .map(rel)
                .filter(|p| p.0.abs() <= e && p.1.abs() <= e)
                .collect();
            let n = pts.len();
            chart
                .draw_series(pts.into_iter().map(|p| Circle::new(p, 2, colour.filled())))
                .map_err(err)?
                .label(format!("{name} ({n})"))
                .legend(move |(x, y)| Circle::new((x + 10, y), 5, colour.filled()));
        }
        let ri = h.hole_radius / MM;
        let circle: Vec<(f64, f64)> = (0..=180)
            .map(|i| {
                let a = i as f64 * std::f64::consts::TAU / 180.0;
                (ri * a.cos(), ri * a.sin())
            })
            .collect();
        chart
            .draw_series(LineSeries::new(circle, BLACK.stroke_width(2)))
            .map_err(err)?
            .label(format!("hole, Ri = {ri:.1} mm"))
            .legend(|(x, y)| Circle::new((x + 10, y), 6, BLACK.stroke_width(2)));
        if let Some(o) = &self.outline {
            let purple = RGBColor(120, 40, 160);
            chart
                .draw_series(LineSeries::new(o.points.clone(), purple.stroke_width(3)))
                .map_err(err)?
                .label(o.name.clone())
                .legend(move |(x, y)| {
                    PathElement::new([(x, y), (x + 20, y)], purple.stroke_width(3))
                });
        }
        // σ_H: a grey line through the axis, beyond the hole on both sides, labelled at one end.
        let a = h.sigma_h_max_azimuth_deg.to_radians();
        let (c, s) = (a.cos(), a.sin());
        let grey = RGBColor(90, 90, 90);
        for sign in [1.0, -1.0] {
            let p0 = (sign * c * ri * 1.15, sign * s * ri * 1.15);
            let p1 = (sign * c * e * 0.92, sign * s * e * 0.92);
            let series = chart
                .draw_series(DashedLineSeries::new([p0, p1], 10, 6, grey.stroke_width(2)))
                .map_err(err)?;
            if sign > 0.0 {
                series.label("σH direction").legend(move |(x, y)| {
                    PathElement::new([(x, y), (x + 20, y)], grey.stroke_width(2))
                });
            }
        }
        let tip = (c * e * 0.8, s * e * 0.8 + 0.04 * e);
        chart
            .draw_series([Text::new("σH", tip, font(LABEL).color(&grey))])
            .map_err(err)?;
        chart
            .configure_series_labels()
            .position(SeriesLabelPosition::UpperRight)
            .label_font(font(LEGEND))
            .background_style(WHITE.mix(0.85))
            .border_style(BLACK)
            .draw()
            .map_err(err)?;
        Ok(())
    }
}

// ---------------------------------------------------------------- grid maps

/// Which block value a [`GridMapFigure`] shows.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum GridQuantity {
    /// Block pressure (MPa).
    Pressure,
    /// Block permeability (Darcy).
    Permeability,
    /// Block porosity.
    Porosity,
}

impl GridQuantity {
    fn label(self) -> &'static str {
        match self {
            GridQuantity::Pressure => "pressure (MPa)",
            GridQuantity::Permeability => "permeability (D)",
            GridQuantity::Porosity => "porosity (-)",
        }
    }
    fn values(self, g: &GridFrame) -> &[f64] {
        match self {
            GridQuantity::Pressure => &g.pressure_mpa,
            GridQuantity::Permeability => &g.permeability_darcy,
            GridQuantity::Porosity => &g.porosity,
        }
    }
}

/// Viridis-like colour map: t in [0, 1] → colour (five control colours, linear in RGB).
pub fn colour_map(t: f64) -> RGBColor {
    const C: [(f64, f64, f64); 5] = [
        (68.0, 1.0, 84.0),
        (59.0, 82.0, 139.0),
        (33.0, 145.0, 140.0),
        (94.0, 201.0, 98.0),
        (253.0, 231.0, 37.0),
    ];
    let t = if t.is_finite() {
        t.clamp(0.0, 1.0)
    } else {
        0.0
    };
    let x = t * 4.0;
    let i = (x.floor() as usize).min(3);
    let f = x - i as f64;
    let mix = |a: f64, b: f64| (a + f * (b - a)).round() as u8;
    RGBColor(
        mix(C[i].0, C[i + 1].0),
        mix(C[i].1, C[i + 1].1),
        mix(C[i].2, C[i + 1].2),
    )
}

/// One z layer of the flow grid seen from above, each polar block filled with the colour
/// of its value, with a colour bar (docs/physics.md §6.2; paper Fig. 11 shows the grid).
#[derive(Debug, Clone)]
pub struct GridMapFigure<'a> {
    /// The grid with its block values.
    pub grid: &'a GridFrame,
    /// Layer index k (< nz).
    pub layer: usize,
    /// Value shown.
    pub quantity: GridQuantity,
    /// Figure title.
    pub title: String,
}

impl Figure for GridMapFigure<'_> {
    fn size(&self) -> (u32, u32) {
        (1000, 860)
    }
    fn draw<DB: DrawingBackend>(&self, root: &DrawingArea<DB, Shift>) -> DrawResult {
        let g = self.grid;
        g.validate().map_err(err)?;
        if self.layer >= g.nz() {
            return Err(format!(
                "layer {} but the grid has {} layers",
                self.layer,
                g.nz()
            ));
        }
        let area = root.titled(&self.title, font(CAPTION)).map_err(err)?;
        let (w, _) = area.dim_in_pixel();
        let (main, bar) = area.split_horizontally(w - 170);
        let lay = SquareLayout::STD;
        let main = lay.fit(&main);
        let vals = self.quantity.values(g);
        let layer: Vec<usize> = (0..g.ntheta)
            .flat_map(|j| (0..g.nr()).map(move |i| (i, j)))
            .map(|(i, j)| g.block_index(i, j, self.layer))
            .collect();
        let (lo, hi) = range(layer.iter().map(|&b| vals[b]));
        let r0 = g.radii[g.nr()] / MM;
        let e = r0 * 1.05;
        let mut chart = ChartBuilder::on(&main)
            .margin(lay.margin)
            .x_label_area_size(lay.xlab)
            .y_label_area_size(lay.ylab)
            .build_cartesian_2d(-e..e, -e..e)
            .map_err(err)?;
        chart
            .configure_mesh()
            .disable_mesh()
            .x_desc("x from hole axis (mm)")
            .y_desc("y from hole axis (mm)")
            .axis_desc_style(font(LABEL))
            .label_style(font(TICK))
            .draw()
            .map_err(err)?;
        let dth = std::f64::consts::TAU / g.ntheta as f64;
        // Arcs drawn with enough chords per block that 20° blocks look round.
        let seg = (64 / g.ntheta).max(2);
        let polygon = |i: usize, j: usize| -> Vec<(f64, f64)> {
            let (ra, rb) = (g.radii[i] / MM, g.radii[i + 1] / MM);
            let mut p = Vec::with_capacity(2 * seg + 2);
            for s in 0..=seg {
                let a = (j as f64 + s as f64 / seg as f64) * dth;
                p.push((rb * a.cos(), rb * a.sin()));
            }
            for s in (0..=seg).rev() {
                let a = (j as f64 + s as f64 / seg as f64) * dth;
                p.push((ra * a.cos(), ra * a.sin()));
            }
            p
        };
        for j in 0..g.ntheta {
            for i in 0..g.nr() {
                let v = vals[g.block_index(i, j, self.layer)];
                let c = colour_map((v - lo) / (hi - lo));
                let poly = polygon(i, j);
                chart
                    .draw_series([Polygon::new(poly.clone(), c.filled())])
                    .map_err(err)?;
                let mut outline = poly;
                outline.push(outline[0]);
                chart
                    .draw_series([PathElement::new(outline, WHITE.mix(0.6).stroke_width(1))])
                    .map_err(err)?;
            }
        }
        let ri = g.radii[0] / MM;
        let circle: Vec<(f64, f64)> = (0..=180)
            .map(|i| {
                let a = i as f64 * std::f64::consts::TAU / 180.0;
                (ri * a.cos(), ri * a.sin())
            })
            .collect();
        chart
            .draw_series(LineSeries::new(circle, BLACK.stroke_width(2)))
            .map_err(err)?;
        // Colour bar: a narrow chart whose y axis is the value.
        let bar = bar.margin(lay.margin + 40, lay.margin + lay.xlab + 40, 10, 0);
        let mut cb = ChartBuilder::on(&bar)
            .margin(5)
            .y_label_area_size(0)
            .right_y_label_area_size(85)
            .x_label_area_size(0)
            .build_cartesian_2d(0.0..1.0, lo..hi)
            .map_err(err)?;
        cb.configure_mesh()
            .disable_mesh()
            .disable_x_axis()
            .y_desc(self.quantity.label())
            .axis_desc_style(font(LABEL))
            .label_style(font(TICK))
            .draw()
            .map_err(err)?;
        let n = 100;
        cb.draw_series((0..n).map(|s| {
            let (a, b) = (s as f64 / n as f64, (s + 1) as f64 / n as f64);
            Rectangle::new(
                [(0.0, lo + a * (hi - lo)), (1.0, lo + b * (hi - lo))],
                colour_map(0.5 * (a + b)).filled(),
            )
        }))
        .map_err(err)?;
        cb.draw_series([Rectangle::new(
            [(0.0, lo), (1.0, hi)],
            BLACK.stroke_width(1),
        )])
        .map_err(err)?;
        Ok(())
    }
}

// ---------------------------------------------------------------- ring profiles

/// A curve as (x, y) points.
pub type Curve = Vec<(f64, f64)>;

/// Analytical σr and σθ as (r mm, σ MPa) curves (e.g. Risnes, see [`risnes_curves`]), with
/// the legend's name for them.
#[derive(Debug, Clone)]
pub struct AnalyticalCurves {
    /// Legend name, e.g. "Risnes et al. (1982)".
    pub name: String,
    pub sigma_r: Curve,
    pub sigma_theta: Curve,
}

/// σr and σθ against radius from one ring profile, with analytical curves: the first set
/// dashed, a second dotted (the TWC figures give Risnes with both readings of the outer
/// stress, docs/physics.md §7.1).
#[derive(Debug, Clone)]
pub struct RingFigure<'a> {
    /// The DEM profile.
    pub ring: &'a RingProfile,
    /// Analytical curve sets, at most two drawn.
    pub analytical: Vec<AnalyticalCurves>,
    /// Hole radius (mm), drawn as a vertical line.
    pub hole_radius_mm: f64,
    /// Figure title.
    pub title: String,
}

/// The Risnes σr and σθ (total stresses) as (r mm, σ MPa) curves on `points` radii.
pub fn risnes_curves(sol: &crate::analytical::RisnesSolution, points: usize) -> (Curve, Curve) {
    let p = sol.profile(points);
    let mpa = crate::units::MPA;
    let sr = p.r.iter().zip(&p.sigma_r).map(|(r, s)| (r / MM, s / mpa));
    let st =
        p.r.iter()
            .zip(&p.sigma_theta)
            .map(|(r, s)| (r / MM, s / mpa));
    (sr.collect(), st.collect())
}

impl Figure for RingFigure<'_> {
    fn size(&self) -> (u32, u32) {
        (1000, 700)
    }
    fn draw<DB: DrawingBackend>(&self, root: &DrawingArea<DB, Shift>) -> DrawResult {
        let area = root.titled(&self.title, font(CAPTION)).map_err(err)?;
        let ring = self.ring;
        let an = &self.analytical[..self.analytical.len().min(2)];
        let an_pts = an
            .iter()
            .flat_map(|c| c.sigma_r.iter().chain(c.sigma_theta.iter()));
        let x = range(
            ring.r_mm
                .iter()
                .copied()
                .chain(an_pts.clone().map(|p| p.0))
                .chain([self.hole_radius_mm]),
        );
        let y = range(
            ring.sigma_r_mpa
                .iter()
                .chain(&ring.sigma_theta_mpa)
                .copied()
                .chain(an_pts.map(|p| p.1))
                .chain([0.0]),
        );
        let x = (x.0 - 0.02 * (x.1 - x.0), x.1 + 0.02 * (x.1 - x.0));
        let y = pad(y, 0.06);
        let mut chart = ChartBuilder::on(&area)
            .margin(15)
            .margin_right(30)
            .x_label_area_size(55)
            .y_label_area_size(80)
            .build_cartesian_2d(x.0..x.1, y.0..y.1)
            .map_err(err)?;
        mesh(
            &mut chart,
            "radius r (mm)",
            "stress (MPa, compression +)",
            RGBColor(235, 235, 235),
        )?;
        let ri = self.hole_radius_mm;
        let grey = RGBColor(110, 110, 110);
        chart
            .draw_series(LineSeries::new(
                [(ri, y.0), (ri, y.1)],
                grey.stroke_width(2),
            ))
            .map_err(err)?
            .label(format!("hole wall, Ri = {ri:.1} mm"))
            .legend(move |(px, py)| {
                PathElement::new([(px, py), (px + 20, py)], grey.stroke_width(2))
            });
        let red = TENSION_COLOUR;
        let blue = SHEAR_COLOUR;
        for (vals, colour, name) in [
            (&ring.sigma_r_mpa, blue, "σr, DEM rings"),
            (&ring.sigma_theta_mpa, red, "σθ, DEM rings"),
        ] {
            let pts: Vec<(f64, f64)> = ring
                .r_mm
                .iter()
                .copied()
                .zip(vals.iter().copied())
                .filter(|p| p.1.is_finite())
                .collect();
            chart
                .draw_series(LineSeries::new(pts.clone(), colour.stroke_width(2)))
                .map_err(err)?;
            chart
                .draw_series(pts.into_iter().map(|p| Circle::new(p, 4, colour.filled())))
                .map_err(err)?
                .label(name)
                .legend(move |(px, py)| {
                    EmptyElement::at((px + 10, py))
                        + PathElement::new([(-10, 0), (10, 0)], colour.stroke_width(2))
                        + Circle::new((0, 0), 4, colour.filled())
                });
        }
        // Dash (size, spacing) of each set, and the legend's dashes to match.
        // (Four legend segments each; the dashed set's last two are empty.)
        type Dash = (u32, u32, [(i32, i32); 4]);
        let dashes: [Dash; 2] = [
            (8, 5, [(0, 7), (13, 20), (20, 20), (20, 20)]),
            (2, 4, [(0, 2), (6, 8), (12, 14), (18, 20)]),
        ];
        for (c, &(size, gap, legend)) in an.iter().zip(&dashes) {
            for (curve, colour, what) in [(&c.sigma_r, blue, "σr"), (&c.sigma_theta, red, "σθ")]
            {
                chart
                    .draw_series(DashedLineSeries::new(
                        curve.iter().copied(),
                        size,
                        gap,
                        colour.mix(0.8).stroke_width(2),
                    ))
                    .map_err(err)?
                    .label(format!("{what}, {}", c.name))
                    .legend(move |(px, py)| {
                        let seg = |k: usize| {
                            let (a, b) = legend[k];
                            PathElement::new([(a, 0), (b, 0)], colour.stroke_width(2))
                        };
                        EmptyElement::at((px, py)) + seg(0) + seg(1) + seg(2) + seg(3)
                    });
            }
        }
        chart
            .configure_series_labels()
            .position(SeriesLabelPosition::LowerRight)
            .label_font(font(LEGEND))
            .background_style(WHITE.mix(0.85))
            .border_style(BLACK)
            .draw()
            .map_err(err)?;
        Ok(())
    }
}

// ---------------------------------------------------------------- all at once

/// Everything a run's figures are drawn from (what `sanding plot DIR` reads back).
#[derive(Debug, Clone)]
pub struct RunFigures<'a> {
    /// Rows of `series.csv`.
    pub series: &'a [SeriesRow],
    /// Break points to map (the caller picks the time window, e.g. after drilling).
    pub breaks: &'a [BreakPoint],
    /// When drilling and flow began, to colour the crack map by phase.
    pub phases: Option<BreakPhases>,
    /// Hole axis, radius and σ_H azimuth.
    pub hole: HoleFrame,
    /// Slab of the crack map (m).
    pub z_range: (f64, f64),
    /// Half-width of the crack map (mm).
    pub crack_half_extent_mm: f64,
    /// Grid snapshot for the maps, and the layer to draw.
    pub grid: Option<(&'a GridFrame, usize)>,
    /// Latest ring profile, with its analytical curves.
    pub ring: Option<(&'a RingProfile, Vec<AnalyticalCurves>)>,
    /// An analytical outline of the yielded zone for the crack map.
    pub outline: Option<Outline>,
    /// Prefix of every title (e.g. the scenario name).
    pub title: String,
}

/// Draws `sand`, `cracks`, `grid_pressure`, `grid_permeability` and `rings` (PNG + SVG) into
/// `dir`, skipping those without data, and returns the paths written.
pub fn draw_all(dir: &Path, f: &RunFigures<'_>) -> Result<Vec<PathBuf>, OutputError> {
    let mut out = Vec::new();
    let t = |s: &str| {
        if f.title.is_empty() {
            s.to_string()
        } else {
            format!("{}: {s}", f.title)
        }
    };
    out.extend(
        SandFigure {
            series: f.series,
            load_steps: load_step_boundaries(f.series),
            title: t("produced sand"),
        }
        .save(&dir.join("sand"))?,
    );
    let (z0, z1) = f.z_range;
    out.extend(
        BreakSectionFigure {
            breaks: f.breaks,
            hole: f.hole,
            z_range: f.z_range,
            half_extent_mm: f.crack_half_extent_mm,
            phases: f.phases,
            outline: f.outline.clone(),
            title: t(&format!(
                "broken bonds, z = {:.1}–{:.1} mm",
                z0 / MM,
                z1 / MM
            )),
        }
        .save(&dir.join("cracks"))?,
    );
    if let Some((grid, layer)) = f.grid {
        for (q, name) in [
            (GridQuantity::Pressure, "grid_pressure"),
            (GridQuantity::Permeability, "grid_permeability"),
        ] {
            out.extend(
                GridMapFigure {
                    grid,
                    layer,
                    quantity: q,
                    title: t(&format!("{}, layer k = {layer}", q.label())),
                }
                .save(&dir.join(name))?,
            );
        }
    }
    if let Some((ring, analytical)) = &f.ring {
        out.extend(
            RingFigure {
                ring,
                analytical: analytical.clone(),
                hole_radius_mm: f.hole.hole_radius / MM,
                title: t(&format!("σr and σθ at t = {:.4} s", ring.time_s)),
            }
            .save(&dir.join("rings"))?,
        );
    }
    Ok(out)
}

#[cfg(test)]
mod tests;
