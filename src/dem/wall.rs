//! Rigid walls: planes of any orientation and vertical cylinders, each with its own
//! stiffness, moved at a set speed or by a servo to a target normal stress (docs/physics.md §1.3, §4.2).
//! Walls are frictionless (the paper): their force on a ball is normal and passes through the
//! centre, so it exerts no moment.

use glam::{DVec2, DVec3};
use serde::{Deserialize, Serialize};

use super::params::{non_negative, positive};
use super::DemError;

/// Wall geometry.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub enum WallShape {
    /// Infinite plane through `point` with unit `normal` pointing into the sample.
    Plane { point: DVec3, normal: DVec3 },
    /// Vertical cylinder around `(axis.x, axis.y)`. With `inside = true` the balls are inside
    /// (the outer wall of a thick-walled cylinder) and the wall pushes them toward the axis;
    /// otherwise they are outside (a borehole liner) and it pushes them away.
    Cylinder {
        axis: DVec2,
        radius: f64,
        inside: bool,
    },
}

/// How the wall's contact area, which turns force into stress, is obtained.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub enum WallArea {
    /// A fixed area (m²).
    Fixed(f64),
    /// A box face: the product of the gaps between two pairs of opposite plane walls,
    /// `[lo1, hi1, lo2, hi2]` (wall indices); it follows those walls as they move.
    BoxFace([usize; 4]),
    /// A cylinder side `2π R h`, with `h` the gap between two plane walls `[lo, hi]`.
    CylinderSide([usize; 2]),
}

/// Servo control of the wall's normal stress (docs/physics.md §4.2).
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct Servo {
    /// Target normal stress (Pa), compression positive.
    pub target: f64,
    /// Relaxation factor α_s of the gain `G = α_s A / (k̄ N_c Δt)`; default 0.5.
    pub relaxation: f64,
    /// Speed limit (m/s); default 0.05 m/s.
    pub max_speed: f64,
}

impl Servo {
    pub fn new(target: f64) -> Self {
        Self {
            target,
            relaxation: 0.5,
            max_speed: 0.05,
        }
    }
}

/// A rigid wall with its state and its measured load.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Wall {
    pub shape: WallShape,
    /// Wall normal stiffness (N/m), in series with the ball's `kn` (docs/physics.md §1.3).
    pub kn: f64,
    pub area: WallArea,
    /// Speed normal to the wall, positive into the sample (m/s); ignored under servo.
    pub velocity: f64,
    pub servo: Option<Servo>,
    /// Measured sum of normal contact forces (N) in the last step.
    pub normal_force: f64,
    /// Measured normal stress (Pa, compression positive) in the last step.
    pub stress: f64,
    /// Number of balls touching the wall in the last step.
    pub contacts: u32,
    /// Mean contact stiffness of those contacts (N/m).
    pub mean_stiffness: f64,
    /// Distance moved since the last neighbour rebuild (m).
    pub(crate) moved: f64,
    /// Balls that may touch the wall before the next rebuild (indices, ascending).
    pub(crate) candidates: Vec<u32>,
    /// Normal force on each candidate in the last step (N).
    pub(crate) cand_force: Vec<f64>,
}

impl Wall {
    pub fn new(shape: WallShape, kn: f64, area: WallArea) -> Result<Self, DemError> {
        positive("wall.kn", kn)?;
        match shape {
            WallShape::Plane { point, normal } => {
                if !point.is_finite() || !normal.is_finite() || normal.length() < 1e-12 {
                    return Err(DemError::Invalid {
                        field: "wall.normal".into(),
                        message: "a plane wall needs a finite point and a non-zero normal".into(),
                    });
                }
            }
            WallShape::Cylinder { radius, .. } => positive("wall.radius", radius)?,
        }
        if let WallArea::Fixed(a) = area {
            positive("wall.area", a)?;
        }
        let shape = match shape {
            WallShape::Plane { point, normal } => WallShape::Plane {
                point,
                normal: normal.normalize(),
            },
            s => s,
        };
        Ok(Self {
            shape,
            kn,
            area,
            velocity: 0.0,
            servo: None,
            normal_force: 0.0,
            stress: 0.0,
            contacts: 0,
            mean_stiffness: 0.0,
            moved: 0.0,
            candidates: Vec::new(),
            cand_force: Vec::new(),
        })
    }

    /// Sets a servo; validates it.
    pub fn with_servo(mut self, servo: Servo) -> Result<Self, DemError> {
        non_negative("servo.target", servo.target)?;
        positive("servo.relaxation", servo.relaxation)?;
        positive("servo.max_speed", servo.max_speed)?;
        self.servo = Some(servo);
        Ok(self)
    }

    /// Signed gap between a ball surface and the wall (m); negative when they overlap.
    /// Also returns the unit direction of the wall's push on the ball.
    #[inline]
    pub fn gap(&self, x: DVec3, r: f64) -> (f64, DVec3) {
        self.shape.gap(x, r)
    }
}

impl WallShape {
    /// See [`Wall::gap`].
    #[inline]
    pub fn gap(&self, x: DVec3, r: f64) -> (f64, DVec3) {
        match *self {
            WallShape::Plane { point, normal } => ((x - point).dot(normal) - r, normal),
            WallShape::Cylinder {
                axis,
                radius,
                inside,
            } => {
                let dxy = DVec2::new(x.x - axis.x, x.y - axis.y);
                let rho = dxy.length();
                let e = if rho > 0.0 {
                    DVec3::new(dxy.x / rho, dxy.y / rho, 0.0)
                } else {
                    DVec3::X
                };
                if inside {
                    (radius - rho - r, -e)
                } else {
                    (rho - radius - r, e)
                }
            }
        }
    }
}

impl Wall {
    /// Moves the wall by `s` (m) into the sample.
    pub(crate) fn advance(&mut self, s: f64) {
        match &mut self.shape {
            WallShape::Plane { point, normal } => *point += *normal * s,
            WallShape::Cylinder { radius, inside, .. } => {
                if *inside {
                    *radius -= s
                } else {
                    *radius += s
                }
            }
        }
        self.moved += s.abs();
    }

    /// Position of a plane wall along its own normal (m); 0 for a cylinder.
    fn offset(&self) -> (DVec3, DVec3) {
        match self.shape {
            WallShape::Plane { point, normal } => (point, normal),
            WallShape::Cylinder { .. } => (DVec3::ZERO, DVec3::Z),
        }
    }
}

/// Distance between two plane walls measured along the first one's normal (m).
pub fn plane_gap(lo: &Wall, hi: &Wall) -> f64 {
    let (plo, nlo) = lo.offset();
    let (phi, _) = hi.offset();
    (phi - plo).dot(nlo).abs()
}

/// Contact area of wall `w` given all walls (m²).
pub fn wall_area(walls: &[Wall], w: usize) -> f64 {
    let gap = |lo: usize, hi: usize| -> f64 { plane_gap(&walls[lo], &walls[hi]) };
    match walls[w].area {
        WallArea::Fixed(a) => a,
        WallArea::BoxFace([a, b, c, d]) => gap(a, b) * gap(c, d),
        WallArea::CylinderSide([lo, hi]) => match walls[w].shape {
            WallShape::Cylinder { radius, .. } => 2.0 * std::f64::consts::PI * radius * gap(lo, hi),
            WallShape::Plane { .. } => 0.0,
        },
    }
}

/// Six plane walls around the box `[lo, hi]`, in the order x−, x+, y−, y+, z−, z+, each with
/// normal stiffness `kn` and an area that follows the other walls.
pub fn box_walls(lo: DVec3, hi: DVec3, kn: f64) -> Result<Vec<Wall>, DemError> {
    if !(hi.x > lo.x && hi.y > lo.y && hi.z > lo.z) {
        return Err(DemError::Invalid {
            field: "box".into(),
            message: format!("upper corner {hi} must exceed lower corner {lo} on every axis"),
        });
    }
    let mut walls = Vec::with_capacity(6);
    for axis in 0..3 {
        let mut n = DVec3::ZERO;
        n[axis] = 1.0;
        let others: Vec<usize> = (0..3).filter(|&a| a != axis).collect();
        let area = WallArea::BoxFace([
            2 * others[0],
            2 * others[0] + 1,
            2 * others[1],
            2 * others[1] + 1,
        ]);
        walls.push(Wall::new(
            WallShape::Plane {
                point: lo,
                normal: n,
            },
            kn,
            area,
        )?);
        walls.push(Wall::new(
            WallShape::Plane {
                point: hi,
                normal: -n,
            },
            kn,
            area,
        )?);
    }
    Ok(walls)
}
