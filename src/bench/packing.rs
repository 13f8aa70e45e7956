//! The benchmark packing: reading a packing file and scaling it by copies or crops for the cost-against-size curve.

use std::io::{BufRead, BufReader, Read};
use std::path::Path;

use glam::DVec3;

use super::BenchError;

/// Reads whitespace-separated `x y z radius` lines in metres (`#` starts a comment);
/// a `.gz` file is decompressed. Refuses, naming the file and line, a line that is not four
/// numbers.
pub fn read_packing(path: &Path) -> Result<Vec<(DVec3, f64)>, BenchError> {
    let bad = |line: Option<usize>, message: String| BenchError::Packing {
        path: path.to_path_buf(),
        line,
        message,
    };
    let file = std::fs::File::open(path).map_err(BenchError::io(path))?;
    let reader: Box<dyn Read> = if path.extension().is_some_and(|e| e == "gz") {
        Box::new(flate2::read::GzDecoder::new(file))
    } else {
        Box::new(file)
    };
    let mut out = Vec::new();
    for (k, line) in BufReader::new(reader).lines().enumerate() {
        let at = Some(k + 1);
        let line = line.map_err(|e| bad(at, e.to_string()))?;
        let body = line.split('#').next().unwrap_or("").trim();
        if body.is_empty() {
            continue;
        }
        let v: Vec<f64> = body
            .split_whitespace()
            .map(|t| t.parse::<f64>())
            .collect::<Result<_, _>>()
            .map_err(|e| bad(at, format!("{e} in {body:?}; expected `x y z radius`")))?;
        if v.len() != 4 {
            return Err(bad(
                at,
                format!("expected 4 numbers `x y z radius`, got {}", v.len()),
            ));
        }
        let (x, r) = (DVec3::new(v[0], v[1], v[2]), v[3]);
        out.push((x, r));
    }
    Ok(out)
}

/// A packing scaled by [`tile_packing`].
#[derive(Debug, Clone, PartialEq)]
pub struct Tiled {
    /// Centre and radius of each ball.
    pub balls: Vec<(DVec3, f64)>,
    /// For each ball, the index of the input ball it copies.
    pub source: Vec<usize>,
    /// The new wall box `(lo, hi)`; `lo` is the old one's.
    pub bounds: (DVec3, DVec3),
}

/// A packing scaled for the cost-against-size curve: along each axis a whole
/// factor `n` ≥ 1 puts `n` copies of the packing side by side, a factor in (0, 1) keeps the
/// balls wholly inside the first fraction of the box. `bounds` is the packing's wall box;
/// copies are spaced by the extent of the balls themselves (which may reach past the walls
/// they were pressed against), so that balls meet at the seams as they meet the walls, and the
/// new wall box spans the copies. Returns the balls and the new wall box. Every copy has the
/// local structure of the original, so the cost per ball should not depend on the factor,
/// unlike generated packings, which settle differently at different sizes.
pub fn tile_packing(
    balls: &[(DVec3, f64)],
    bounds: (DVec3, DVec3),
    factors: [f64; 3],
) -> Result<Tiled, BenchError> {
    let (lo, hi) = bounds;
    let (blo, bhi) = bounding_box(balls);
    let period = (bhi - blo).max(hi - lo);
    let mut copies = [1usize; 3];
    let mut new_hi = hi;
    for k in 0..3 {
        let f = factors[k];
        if (1.0..=100.0).contains(&f) && f.fract() == 0.0 {
            copies[k] = f as usize;
            new_hi[k] = hi[k] + (f - 1.0) * period[k];
        } else if f > 0.0 && f < 1.0 {
            new_hi[k] = lo[k] + f * (hi[k] - lo[k]);
        } else {
            return Err(BenchError::Tile(format!(
                "tile factor {} (axis {}) must be a whole number of copies from 1 to 100 or a \
                 fraction in (0, 1) to crop",
                f,
                ["x", "y", "z"][k]
            )));
        }
    }
    let kept: Vec<usize> = (0..balls.len())
        .filter(|&k| {
            let (x, r) = balls[k];
            (0..3).all(|a| factors[a] >= 1.0 || x[a] + r <= new_hi[a])
        })
        .collect();
    if kept.is_empty() {
        return Err(BenchError::Tile("tile factors crop away every ball".into()));
    }
    let n = kept.len() * copies.iter().product::<usize>();
    let mut t = Tiled {
        balls: Vec::with_capacity(n),
        source: Vec::with_capacity(n),
        bounds: (lo, new_hi),
    };
    for i in 0..copies[0] {
        for j in 0..copies[1] {
            for l in 0..copies[2] {
                let shift = DVec3::new(i as f64, j as f64, l as f64) * period;
                for &k in &kept {
                    t.balls.push((balls[k].0 + shift, balls[k].1));
                    t.source.push(k);
                }
            }
        }
    }
    Ok(t)
}

/// The box the balls of a packing fill (sphere extents).
pub fn bounding_box(balls: &[(DVec3, f64)]) -> (DVec3, DVec3) {
    let mut lo = DVec3::splat(f64::INFINITY);
    let mut hi = DVec3::splat(f64::NEG_INFINITY);
    for &(x, r) in balls {
        lo = lo.min(x - r);
        hi = hi.max(x + r);
    }
    (lo, hi)
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Copies keep every ball and shift by the balls' own extent; a fraction keeps only the
    /// balls wholly inside the cropped box; other factors are refused with the axis named.
    #[test]
    fn tile_packing_copies_and_crops() {
        // Two balls pressed 0.1 past the walls of the unit box.
        let balls = [
            (DVec3::new(0.4, 0.5, 0.5), 0.5),
            (DVec3::new(0.8, 0.5, 0.5), 0.3),
        ];
        let b = (DVec3::ZERO, DVec3::ONE);
        let Tiled {
            balls: t,
            source,
            bounds: (lo, hi),
        } = tile_packing(&balls, b, [3.0, 1.0, 2.0]).unwrap();
        assert_eq!(source, [0, 1].repeat(6));
        assert_eq!(t.len(), 12);
        // extent along x: −0.1 … 1.1, period 1.2; along z: 0 … 1, period 1.
        assert_eq!(lo, DVec3::ZERO);
        assert!((hi - DVec3::new(1.0 + 2.0 * 1.2, 1.0, 2.0)).length() < 1e-12);
        assert!(t
            .iter()
            .any(|&(x, _)| (x - DVec3::new(0.8 + 2.4, 0.5, 1.5)).length() < 1e-12));
        let c = tile_packing(&balls, b, [0.9, 1.0, 1.0]).unwrap();
        let (c, hi) = (c.balls, c.bounds.1);
        assert_eq!(c, vec![balls[0]]);
        assert!((hi.x - 0.9).abs() < 1e-12);
        for bad in [
            [2.5, 1.0, 1.0],
            [1.0, 0.0, 1.0],
            [1.0, 1.0, f64::NAN],
            [101.0, 1.0, 1.0],
        ] {
            let e = tile_packing(&balls, b, bad).unwrap_err().to_string();
            assert!(e.contains("whole number of copies"), "{e}");
        }
        let e = tile_packing(&balls, b, [0.1, 1.0, 1.0])
            .unwrap_err()
            .to_string();
        assert!(e.contains("every ball"), "{e}");
    }
}
