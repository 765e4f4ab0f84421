//! Hulls for the far level of collision detection: the axis-aligned box ("square hull" of the
//! paper), the bounding circle, and the convex hull of a point set.

use crate::math::{Vec2, cross};

/// An axis-aligned box, m.
#[derive(serde::Serialize, serde::Deserialize, Debug, Clone, Copy, PartialEq)]
pub struct Aabb {
    /// Lower-left corner.
    pub min: Vec2,
    /// Upper-right corner.
    pub max: Vec2,
}

impl Aabb {
    /// The smallest box containing `points` (an inverted empty box for no points).
    pub fn from_points(points: &[Vec2]) -> Self {
        let mut min = Vec2::splat(f64::INFINITY);
        let mut max = Vec2::splat(f64::NEG_INFINITY);
        for p in points {
            min = min.min(*p);
            max = max.max(*p);
        }
        Self { min, max }
    }

    /// Whether the closed boxes share a point.
    #[inline]
    pub fn overlaps(&self, other: &Aabb) -> bool {
        self.min.x <= other.max.x
            && other.min.x <= self.max.x
            && self.min.y <= other.max.y
            && other.min.y <= self.max.y
    }

    /// The box grown by `margin` on every side.
    #[inline]
    pub fn expanded(&self, margin: f64) -> Self {
        Self {
            min: self.min - Vec2::splat(margin),
            max: self.max + Vec2::splat(margin),
        }
    }

    /// The smallest box containing both.
    #[inline]
    pub fn union(&self, other: &Aabb) -> Self {
        Self {
            min: self.min.min(other.min),
            max: self.max.max(other.max),
        }
    }

    /// Width and height.
    #[inline]
    pub fn size(&self) -> Vec2 {
        self.max - self.min
    }
}

/// A bounding circle ("circle hull"), m.
#[derive(serde::Serialize, serde::Deserialize, Debug, Clone, Copy, PartialEq)]
pub struct BoundingCircle {
    /// Centre.
    pub center: Vec2,
    /// Radius.
    pub radius: f64,
}

impl BoundingCircle {
    /// Whether the closed discs share a point.
    #[inline]
    pub fn overlaps(&self, other: &BoundingCircle) -> bool {
        let r = self.radius + other.radius;
        self.center.distance_squared(other.center) <= r * r
    }

    /// The circle grown by `margin`.
    #[inline]
    pub fn expanded(&self, margin: f64) -> Self {
        Self {
            center: self.center,
            radius: self.radius + margin,
        }
    }

    /// The square hull of the circle.
    #[inline]
    pub fn aabb(&self) -> Aabb {
        Aabb {
            min: self.center - Vec2::splat(self.radius),
            max: self.center + Vec2::splat(self.radius),
        }
    }
}

/// Convex hull of `points` by Andrew's monotone chain, counter-clockwise, without collinear
/// points, starting at the lowest-leftmost point. Fewer than three distinct non-collinear points
/// give what is left (possibly fewer than three points).
pub fn convex_hull(points: &[Vec2]) -> Vec<Vec2> {
    let mut pts: Vec<Vec2> = points.iter().copied().filter(|p| p.is_finite()).collect();
    pts.sort_by(|a, b| a.x.total_cmp(&b.x).then(a.y.total_cmp(&b.y)));
    pts.dedup();
    if pts.len() < 3 {
        return pts;
    }
    let mut hull: Vec<Vec2> = Vec::with_capacity(2 * pts.len());
    for pass in 0..2 {
        let start = hull.len();
        let iter: Box<dyn Iterator<Item = &Vec2>> = if pass == 0 {
            Box::new(pts.iter())
        } else {
            Box::new(pts.iter().rev())
        };
        for &p in iter {
            while hull.len() >= start + 2
                && cross(
                    hull[hull.len() - 1] - hull[hull.len() - 2],
                    p - hull[hull.len() - 2],
                ) <= 0.0
            {
                hull.pop();
            }
            hull.push(p);
        }
        hull.pop();
    }
    hull
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn hull_of_square_with_inner_and_collinear_points() {
        let pts = [
            Vec2::new(0.0, 0.0),
            Vec2::new(1.0, 0.0),
            Vec2::new(0.5, 0.0),
            Vec2::new(1.0, 1.0),
            Vec2::new(0.0, 1.0),
            Vec2::new(0.5, 0.5),
        ];
        let h = convex_hull(&pts);
        assert_eq!(
            h,
            vec![
                Vec2::new(0.0, 0.0),
                Vec2::new(1.0, 0.0),
                Vec2::new(1.0, 1.0),
                Vec2::new(0.0, 1.0)
            ]
        );
    }

    #[test]
    fn overlap_predicates() {
        let a = Aabb {
            min: Vec2::ZERO,
            max: Vec2::ONE,
        };
        let b = Aabb {
            min: Vec2::new(1.0, 0.5),
            max: Vec2::new(2.0, 2.0),
        };
        let c = Aabb {
            min: Vec2::new(1.1, 0.5),
            max: Vec2::new(2.0, 2.0),
        };
        assert!(a.overlaps(&b));
        assert!(!a.overlaps(&c));
        let p = BoundingCircle {
            center: Vec2::ZERO,
            radius: 1.0,
        };
        let q = BoundingCircle {
            center: Vec2::new(1.5, 1.5),
            radius: 1.0,
        };
        assert!(!p.overlaps(&q));
        assert!(a.overlaps(&c.expanded(0.1)));
    }
}
