use super::*;

const RI: f64 = 8.0 * MM;

fn brk(r: f64, az_deg: f64, mode: BreakMode) -> BreakPoint {
    let a = az_deg.to_radians();
    BreakPoint {
        time: 0.1,
        pos: DVec3::new(1e-3 + r * a.cos(), -2e-3 + r * a.sin(), 0.0075),
        mode,
    }
}

fn hole(sigma_h_max_deg: f64) -> HoleFrame {
    HoleFrame::new([1e-3, -2e-3], RI, sigma_h_max_deg)
}

/// 720 azimuths × 10 radii from Ri to Ri + 2.7 mm, alternating modes.
fn uniform_ring() -> Vec<BreakPoint> {
    let mut v = Vec::new();
    for a in 0..720 {
        for k in 0..10 {
            let mode = if (a + k) % 2 == 0 {
                BreakMode::Tension
            } else {
                BreakMode::Shear
            };
            v.push(brk(RI + k as f64 * 0.3 * MM, 0.25 + 0.5 * a as f64, mode));
        }
    }
    v
}

#[test]
fn percentile_interpolates() {
    let mut v = vec![3.0, 1.0, 2.0, 4.0];
    assert_eq!(percentile(&mut v, 0.0), Some(1.0));
    assert_eq!(percentile(&mut v, 1.0), Some(4.0));
    assert!((percentile(&mut v, 0.9).unwrap() - 3.7).abs() < 1e-12);
    assert_eq!(percentile(&mut [], 0.5), None);
}

#[test]
fn uniform_ring_has_equal_depths_and_unit_ratio() {
    let breaks = uniform_ring();
    let h = hole(0.0);
    let depth = failed_zone_depth_mm(&breaks, &h);
    // 200 radii per sector, 20 at each r_k: the 90th percentile is r8 + 0.1 (r9 − r8).
    for d in &depth {
        assert!((d - 2.43).abs() < 1e-9, "{d}");
    }
    let m = compute(&MetricsInput {
        hole: h,
        breaks: &breaks,
        balls: &[],
        ring: None,
        series: &[],
        onset: OnsetCriterion::default(),
    });
    assert!((m.depth_ratio_h_big_h - 1.0).abs() < 1e-9);
    assert!((m.failed_zone_depth_max_mm - 2.43).abs() < 1e-9);
    // No lobes: no breakout direction, failure all round.
    assert_eq!(m.breakout_azimuth_deg, None);
    assert_eq!(m.breakout_width_deg, Some(180.0));
    assert!(m.breakout_axis_strength_counts.unwrap() < 1e-9);
    assert_eq!(m.breakout_width_counts_deg, Some(180.0));
    let tot = m.angular_distribution.total();
    assert!(tot.iter().all(|&c| c == 200));
    assert_eq!(m.n_breaks, 7200);
    assert!(m.wellbore_ellipse.is_none());
    // Removal events are not cracks.
    let mut more = breaks.clone();
    more.push(brk(RI + 20.0 * MM, 3.0, BreakMode::Removal));
    assert_eq!(failed_zone_depth_mm(&more, &h), depth);
}

/// A V-shaped breakout pair along σh (σ_H at 30°, σh at 120°/300°): within ±30° of the σh
/// axis the depth falls linearly from 6 mm to 0; 10 breaks per 0.5° of azimuth; plus a
/// sparse shallow ring (one break per 2° at 0.3 mm).
fn v_lobes() -> Vec<BreakPoint> {
    let mut v = Vec::new();
    for centre in [120.0, 300.0] {
        for a in 0..120 {
            let delta: f64 = -30.0 + 0.25 + 0.5 * a as f64;
            let d = 6.0 * MM * (1.0 - delta.abs() / 30.0);
            for k in 0..10 {
                v.push(brk(
                    RI + d * k as f64 / 9.0,
                    centre + delta,
                    BreakMode::Shear,
                ));
            }
        }
    }
    for a in 0..180 {
        v.push(brk(RI + 0.3 * MM, 1.0 + 2.0 * a as f64, BreakMode::Tension));
    }
    v
}

#[test]
fn v_shaped_lobes_give_ratio_azimuth_and_width() {
    let breaks = v_lobes();
    let h = hole(30.0);
    let m = compute(&MetricsInput {
        hole: h,
        breaks: &breaks,
        balls: &[],
        ring: None,
        series: &[],
        onset: OnsetCriterion::default(),
    });
    for az in [m.breakout_azimuth_deg, m.breakout_azimuth_counts_deg] {
        let az = az.unwrap();
        assert!((az - 120.0).abs() < 0.5, "azimuth {az}");
    }
    assert!(m.breakout_axis_strength.unwrap() > 0.5);
    assert!(m.breakout_axis_strength_counts.unwrap() > 0.5);
    // Counts: six lobe sectors of 200 breaks at each end plus the ring (folded 410) over a
    // folded baseline of 10: 5 sectors between the outer centres plus 2 × 205/400 at edges.
    let w = m.breakout_width_counts_deg.unwrap();
    assert!(
        (w - (50.0 + 10.0 * 410.0 / 400.0)).abs() < 1e-9,
        "width {w}"
    );
    // Depth: the sector depths fall linearly (∝ 30° − |δ| at the centres δ = 5, 15, 25°),
    // so the binned peak is the δ = 5° value and half of it is crossed at δ = 17.5°: 35°
    // (the continuous V's FWHM is 30°; the resolution is about one sector).
    let w = m.breakout_width_deg.unwrap();
    assert!((w - 35.0).abs() < 1e-6, "width {w}");
    // Depth along σ_H is the shallow ring (0.3 mm), along σh several mm: a V, not a ring.
    let r = m.depth_ratio_h_big_h;
    assert!(r > 5.0, "ratio {r}");
    let d = &m.failed_zone_depth_mm;
    assert!(d[11] > d[10] && d[12] > d[13] && d[10] > d[9] && d[13] > d[14]);
    assert!((d[3] - 0.3).abs() < 1e-9);
    assert!(m.failed_zone_depth_max_mm < 6.0 && m.failed_zone_depth_max_mm > 4.0);
}

#[test]
fn width_is_the_lobe_width_for_a_rectangular_lobe() {
    let mut counts = vec![0.0; N_SECTORS];
    for c in &mut counts[10..14] {
        *c = 50.0;
    }
    assert_eq!(breakout_width_deg(&counts, 120.0), Some(40.0));
    // The lobe straddles 0°/180°: folding and wrapping handle it.
    let mut counts = vec![0.0; N_SECTORS];
    for s in [16, 17, 18, 19, 34, 35, 0, 1] {
        counts[s] = 7.0;
    }
    assert_eq!(breakout_width_deg(&counts, 179.0), Some(40.0));
    assert_eq!(breakout_width_deg(&[0.0; N_SECTORS], 0.0), None);
}

fn ellipse_point(c: [f64; 2], a: f64, b: f64, phi_deg: f64, t: f64) -> [f64; 2] {
    let (cp, sp) = (phi_deg.to_radians().cos(), phi_deg.to_radians().sin());
    let (u, v) = (a * t.cos(), b * t.sin());
    [c[0] + u * cp - v * sp, c[1] + u * sp + v * cp]
}

fn check_ellipse(e: &EllipseFit, c_mm: [f64; 2], a_mm: f64, b_mm: f64, phi: f64) {
    assert!((e.center_mm[0] - c_mm[0]).abs() < 1e-6, "{e:?}");
    assert!((e.center_mm[1] - c_mm[1]).abs() < 1e-6, "{e:?}");
    assert!((e.semi_major_mm - a_mm).abs() < 1e-6, "{e:?}");
    assert!((e.semi_minor_mm - b_mm).abs() < 1e-6, "{e:?}");
    assert!((e.orientation_deg - phi).abs() < 1e-6, "{e:?}");
    assert!((e.aspect_ratio - a_mm / b_mm).abs() < 1e-9);
    assert!(e.rms_residual_mm < 1e-6);
}

#[test]
fn known_ellipse_is_recovered() {
    let c = [0.3 * MM, -0.2 * MM];
    let pts: Vec<[f64; 2]> = (0..40)
        .map(|i| ellipse_point(c, 10.0 * MM, 7.0 * MM, 115.0, 0.1 + i as f64 * 0.157))
        .collect();
    let e = fit_ellipse(&pts).unwrap();
    check_ellipse(&e, [0.3, -0.2], 10.0, 7.0, 115.0);
    assert_eq!(e.n_points, 40);
    assert!(fit_ellipse(&pts[..4]).is_none());
}

#[test]
fn cavity_wall_picks_the_innermost_balls_and_fits_the_ellipse() {
    let h = hole(0.0);
    let c = [0.2 * MM, 0.1 * MM];
    let mut balls = Vec::new();
    for i in 0..720 {
        let t = i as f64 * std::f64::consts::TAU / 720.0;
        let w = ellipse_point(c, 9.0 * MM, 8.0 * MM, 30.0, t);
        // A ball of radius 0.2 mm touching the wall from outside, and one further out.
        let rad = 0.2 * MM;
        let dir = glam::DVec2::new(w[0], w[1]).normalize();
        let centre = glam::DVec2::new(w[0], w[1]) + dir * rad;
        let out = centre + dir * 1.0 * MM;
        for p in [centre, out] {
            balls.push((DVec3::new(h.center[0] + p.x, h.center[1] + p.y, 0.0), rad));
        }
    }
    let wall = cavity_wall(&balls, &h);
    assert_eq!(wall.len(), N_SECTORS);
    let e = fit_ellipse(&wall).unwrap();
    check_ellipse(&e, [0.2, 0.1], 9.0, 8.0, 30.0);
}

#[test]
fn ring_profile_peak_gives_plastic_width() {
    let r: Vec<f64> = (0..23).map(|i| 8.0 + i as f64).collect();
    let ring = RingProfile {
        time_s: 0.0,
        sigma_r_mpa: r.iter().map(|x| 60.0 * (1.0 - 64.0 / (x * x))).collect(),
        sigma_theta_mpa: r.iter().map(|x| 100.0 - (x - 11.3).powi(2)).collect(),
        r_mm: r,
    };
    let w = plastic_width_mm(&ring, 8.0).unwrap();
    assert!((w - 3.3).abs() < 1e-9, "{w}");
    // Peak on a sample and at the wall end.
    let mut ring2 = ring.clone();
    ring2.sigma_theta_mpa = ring.r_mm.iter().map(|x| -(x - 8.0)).collect();
    assert_eq!(plastic_width_mm(&ring2, 8.0), Some(0.0));
    assert_eq!(plastic_width_mm(&RingProfile::default(), 8.0), None);
}

#[test]
fn onset_is_the_first_row_above_threshold() {
    let row = |t: f64, step: u32, m: f64| SeriesRow {
        time_s: t,
        load_step: step,
        produced_mass_g: m,
        produced_count: 0,
        sanding_rate_g_s: f64::NAN,
        ..SeriesRow::default()
    };
    let s = vec![
        row(0.0, 0, 0.0),
        row(0.1, 0, 0.0),
        row(0.2, 1, 0.001),
        row(0.3, 2, 0.5),
    ];
    let o = sanding_onset(&s, &OnsetCriterion::default()).unwrap();
    assert_eq!((o.time_s, o.load_step), (0.2, 1));
    let crit = OnsetCriterion {
        threshold_g: 0.1,
        ..Default::default()
    };
    assert_eq!(sanding_onset(&s, &crit).unwrap().load_step, 2);
    let crit = OnsetCriterion {
        threshold_g: 1.0,
        ..Default::default()
    };
    assert!(sanding_onset(&s, &crit).is_none());
}

#[test]
fn metrics_serialise_with_documented_keys() {
    let breaks = v_lobes();
    let m = compute(&MetricsInput {
        hole: hole(30.0),
        breaks: &breaks,
        balls: &[],
        ring: None,
        series: &[],
        onset: OnsetCriterion::default(),
    });
    let j = serde_json::to_value(&m).unwrap();
    for key in [
        "failed_zone_depth_mm",
        "failed_zone_depth_max_mm",
        "depth_ratio_h_H",
        "breakout_azimuth_deg",
        "breakout_width_deg",
        "wellbore_ellipse",
        "plastic_width_mm",
        "onset_time_s",
        "onset_load_step",
        "angular_distribution",
        "breaks_near_sigma_h",
        "breaks_near_sigma_H",
        "v_shape_ratio",
    ] {
        assert!(j.get(key).is_some(), "missing {key}");
    }
    assert_eq!(j["failed_zone_depth_mm"].as_array().unwrap().len(), 36);
}

#[test]
fn v_shape_counts_split_every_crack_between_the_two_axes() {
    // Uniform ring: 720 azimuths 0.25° + 0.5° k, so exactly half lie within 45° of either axis.
    let ring = uniform_ring();
    for az in [0.0, 30.0, 90.0] {
        let (n_h, n_big) = v_shape_counts(&ring, &hole(az));
        assert_eq!((n_h, n_big), (3600, 3600), "σ_H at {az}°");
        assert_eq!(v_shape_ratio(n_h, n_big), 1.0);
    }
    // Lobes at 120° ± 30° and 300° ± 30°, σ_H at 31° (σh quadrants (76°, 166°) and
    // (256°, 346°), whose edges no crack sits on): 2 × 1200 lobe cracks plus 2 × 45 of the
    // shallow ring's odd azimuths on the σh side, the other 90 on the σ_H side.
    let v = v_lobes();
    let (n_h, n_big) = v_shape_counts(&v, &hole(31.0));
    assert_eq!((n_h, n_big), (2490, 90));
    assert!((v_shape_ratio(n_h, n_big) - 2491.0 / 91.0).abs() < 1e-12);
    // The same cracks with σ_H along the lobes: the ratio inverts.
    let (a, b) = v_shape_counts(&v, &hole(121.0));
    assert_eq!((a, b), (90, 2490));
    // Nothing broken: ratio 1.
    assert_eq!(v_shape_ratio(0, 0), 1.0);
}

/// The failed zone stops at the first radial gap wider than `depth_gap_mm`: cracks beyond
/// it (say at a block's corners) do not set the depth, a sector whose nearest crack is that
/// far from the wall has none, and a chain of cracks closer than the gap is followed out.
#[test]
fn failed_zone_stops_at_the_first_wide_gap() {
    let mut breaks = Vec::new();
    // Sector 0 (5°): 20 cracks from Ri to Ri + 1.9 mm, then 20 far ones at Ri + 40 mm.
    for k in 0..20 {
        breaks.push(brk(RI + k as f64 * 0.1 * MM, 5.0, BreakMode::Tension));
        breaks.push(brk(RI + 40.0 * MM, 5.0, BreakMode::Tension));
    }
    // Sector 9 (95°): cracks only 5 mm and more from the wall.
    for k in 0..10 {
        breaks.push(brk(
            RI + (5.0 + k as f64 * 0.1) * MM,
            95.0,
            BreakMode::Shear,
        ));
    }
    // Sector 18 (185°): a chain from the wall, one crack every 2.5 mm up to 20 mm.
    for k in 0..=8 {
        breaks.push(brk(RI + k as f64 * 2.5 * MM, 185.0, BreakMode::Tension));
    }
    // Sector 27 (275°): a crack 1 mm inside the wall (between balls that straddle it), then
    // cracks 2.5 and 5 mm out: the first is within the gap of the wall, not of the crack
    // inside it, so all three are attached.
    for x in [-1.0, 2.5, 5.0] {
        breaks.push(brk(RI + x * MM, 275.0, BreakMode::Tension));
    }
    let gap = hole(0.0).with_depth_gap_mm(3.0);
    let d = failed_zone_depth_mm(&breaks, &gap);
    // 90th percentile of −1, 2.5, 5 mm: 4.5 mm.
    assert!((d[27] - 4.5).abs() < 1e-9, "{}", d[27]);
    // 90th percentile of the 20 attached radii 0, 0.1, …, 1.9 mm: 1.71 mm.
    assert!((d[0] - 1.71).abs() < 1e-9, "{}", d[0]);
    assert_eq!(d[9], 0.0);
    // 90th percentile of 0, 2.5, …, 20 mm (9 radii): 18 mm.
    assert!((d[18] - 18.0).abs() < 1e-9, "{}", d[18]);
    // Without a gap limit every crack counts: the far ones set sector 0's depth.
    let all = failed_zone_depth_mm(&breaks, &hole(0.0));
    assert!((all[0] - 40.0).abs() < 1e-9, "{}", all[0]);
    assert!(all[9] > 5.0);
    assert_eq!(all[18], d[18]);
}
