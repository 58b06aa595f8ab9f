//! A tag's four corners in the image, in the convention of docs/design.md:
//! pixels, (0,0) the centre of the top-left pixel; the printed tag's
//! top-left, top-right, bottom-right and bottom-left, in that order.

use serde::{Deserialize, Serialize};

/// A tag's four corners (pixels), in docs/design.md's order.
#[derive(Clone, Copy, Debug, Default, PartialEq, Serialize, Deserialize)]
#[serde(transparent)]
pub struct Corners(pub [[f64; 2]; 4]);

impl Corners {
    /// The shortest of the four edges (pixels).
    pub fn shortest_edge_px(&self) -> f64 {
        let c = &self.0;
        (0..4).map(|i| (c[i][0] - c[(i + 1) % 4][0]).hypot(c[i][1] - c[(i + 1) % 4][1])).fold(f64::INFINITY, f64::min)
    }

    /// The mean of the four corners.
    pub fn centre(&self) -> [f64; 2] {
        let c = &self.0;
        [c.iter().map(|p| p[0]).sum::<f64>() / 4.0, c.iter().map(|p| p[1]).sum::<f64>() / 4.0]
    }

    /// The largest distance of a corner from the same corner of `other` (pixels).
    pub fn largest_gap_px(&self, other: &Corners) -> f64 {
        self.0.iter().zip(&other.0).map(|(a, b)| (a[0] - b[0]).hypot(a[1] - b[1])).fold(0.0, f64::max)
    }

    /// Each corner moved on by the same corner of `step`.
    pub fn moved_by(&self, step: &Corners) -> Corners {
        Corners(std::array::from_fn(|i| [self.0[i][0] + step.0[i][0], self.0[i][1] + step.0[i][1]]))
    }

    /// How far each corner moved from `from` to these.
    pub fn step_from(&self, from: &Corners) -> Corners {
        Corners(std::array::from_fn(|i| [self.0[i][0] - from.0[i][0], self.0[i][1] - from.0[i][1]]))
    }

    /// The same corners shifted by `(dx, dy)` pixels (a region's to the frame's).
    pub fn shifted(&self, dx: f64, dy: f64) -> Corners {
        Corners(self.0.map(|c| [c[0] + dx, c[1] + dy]))
    }

    /// Whether every coordinate is finite.
    pub fn is_finite(&self) -> bool {
        self.0.iter().flatten().all(|v| v.is_finite())
    }
}

impl std::ops::Deref for Corners {
    type Target = [[f64; 2]; 4];
    fn deref(&self) -> &Self::Target {
        &self.0
    }
}

impl std::ops::DerefMut for Corners {
    fn deref_mut(&mut self) -> &mut Self::Target {
        &mut self.0
    }
}

impl<'a> IntoIterator for &'a mut Corners {
    type Item = &'a mut [f64; 2];
    type IntoIter = std::slice::IterMut<'a, [f64; 2]>;
    fn into_iter(self) -> Self::IntoIter {
        self.0.iter_mut()
    }
}

impl<'a> IntoIterator for &'a Corners {
    type Item = &'a [f64; 2];
    type IntoIter = std::slice::Iter<'a, [f64; 2]>;
    fn into_iter(self) -> Self::IntoIter {
        self.0.iter()
    }
}

impl From<[[f64; 2]; 4]> for Corners {
    fn from(c: [[f64; 2]; 4]) -> Self {
        Corners(c)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_square_s_edges_centre_and_steps() {
        let a = Corners([[0.0, 0.0], [10.0, 0.0], [10.0, 8.0], [0.0, 8.0]]);
        assert_eq!(a.shortest_edge_px(), 8.0);
        assert_eq!(a.centre(), [5.0, 4.0]);
        let b = a.shifted(3.0, 4.0);
        assert_eq!(b.largest_gap_px(&a), 5.0);
        assert_eq!(a.moved_by(&b.step_from(&a)), b);
        assert!(a.is_finite() && !Corners([[f64::NAN, 0.0]; 4]).is_finite());
    }
}
