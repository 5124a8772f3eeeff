//! What AWE reads and how it fails: the trajectory (rows of one width), the distance metric,
//! and the errors of a bad input. Shared by the extraction modes of [`super::awe`] and
//! robot-awe's reference programme ([`super::awe_reference`]), which depends on nothing else.

use nalgebra::{Quaternion, UnitQuaternion};

/// How the distance of a frame to a span's interpolation is measured.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Metric {
    /// Euclidean point-to-segment distance on the whole row (e.g. joints and gripper).
    PosOnly,
    /// Rows are `[x, y, z, qx, qy, qz, qw]`: point-to-segment distance of the position plus
    /// the angle between the orientation and the one slerped at the frame's time fraction.
    Geometric,
}

#[derive(Clone, Debug, PartialEq)]
pub struct Trajectory<'a> {
    pub width: usize,
    pub data: &'a [f64],
}

impl Trajectory<'_> {
    pub fn frames(&self) -> usize {
        self.data.len() / self.width
    }

    pub(crate) fn row(&self, i: usize) -> &[f64] {
        &self.data[i * self.width..(i + 1) * self.width]
    }

    /// Checks that the values form whole rows of finite numbers.
    pub(crate) fn check_values(&self) -> Result<(), AweError> {
        if self.width == 0 || !self.data.len().is_multiple_of(self.width) {
            return Err(AweError::Shape { len: self.data.len(), width: self.width });
        }
        match self.data.iter().enumerate().find(|(_, v)| !v.is_finite()) {
            Some((i, value)) => {
                Err(AweError::NotFinite { frame: i / self.width, column: i % self.width, value: *value })
            }
            None => Ok(()),
        }
    }

    /// Checks the values and that there are at least two frames to extract waypoints from.
    pub(crate) fn check_extractable(&self, threshold: f64) -> Result<(), AweError> {
        if !(threshold.is_finite() && threshold > 0.0) {
            return Err(AweError::Threshold(threshold));
        }
        self.check_values()?;
        match self.frames() {
            frames if frames < 2 => Err(AweError::TooShort(frames)),
            _ => Ok(()),
        }
    }

    /// The unit orientation of each row `[x, y, z, qx, qy, qz, qw]`.
    pub(crate) fn orientations(&self) -> Result<Vec<UnitQuaternion<f64>>, AweError> {
        if self.width != 7 {
            return Err(AweError::GeometricWidth(self.width));
        }
        (0..self.frames())
            .map(|i| {
                let r = self.row(i);
                let q = Quaternion::new(r[6], r[3], r[4], r[5]);
                if q.norm() < 1e-12 {
                    Err(AweError::ZeroQuaternion(i))
                } else {
                    Ok(UnitQuaternion::from_quaternion(q))
                }
            })
            .collect()
    }
}

#[derive(Clone, Debug, PartialEq, thiserror::Error)]
pub enum AweError {
    #[error("threshold {0} must be a positive number")]
    Threshold(f64),
    #[error("the trajectory needs at least 2 frames (it has {0})")]
    TooShort(usize),
    #[error("the trajectory has {len} values, not a multiple of its width {width}")]
    Shape { len: usize, width: usize },
    #[error("the geometric metric needs rows of 7 values [x, y, z, qx, qy, qz, qw], not {0}")]
    GeometricWidth(usize),
    #[error("frame {frame}, column {column}: {value} is not a finite number")]
    NotFinite { frame: usize, column: usize, value: f64 },
    #[error("frame {0}: the orientation quaternion has zero length")]
    ZeroQuaternion(usize),
    #[error("the gripper column has {got} values for {frames} frames")]
    GripperLength { got: usize, frames: usize },
}
