//! Denavit–Hartenberg forward kinematics, the reference the MJCF models are tested against.
//!
//! Pure math (nalgebra), no MuJoCo. `physics.rs` reads the simulated flange pose; the tests in
//! `tests/sim_models.rs` compare the two at random joint configurations.

use nalgebra::{Isometry3, Matrix4, Rotation3, Translation3, UnitQuaternion, Vector3};

pub use crate::config::{DhConvention, DhRow, DhTable};

fn rot_z(q: f64) -> Isometry3<f64> {
    Isometry3::from_parts(
        Translation3::identity(),
        UnitQuaternion::from_axis_angle(&Vector3::z_axis(), q),
    )
}

fn rot_x(alpha: f64) -> Isometry3<f64> {
    Isometry3::from_parts(
        Translation3::identity(),
        UnitQuaternion::from_axis_angle(&Vector3::x_axis(), alpha),
    )
}

fn trans(x: f64, z: f64) -> Isometry3<f64> {
    Isometry3::from_parts(Translation3::new(x, 0.0, z), UnitQuaternion::identity())
}

impl DhTable {
    /// Flange pose in the base frame for joint angles `q` (one per row).
    pub fn forward(&self, q: &[f64]) -> Isometry3<f64> {
        assert_eq!(q.len(), self.rows.len(), "one joint angle per DH row");
        let mut pose = Isometry3::identity();
        for (row, &qi) in self.rows.iter().zip(q) {
            let link = match self.convention {
                DhConvention::Standard => {
                    rot_z(qi) * trans(0.0, row.d) * trans(row.a, 0.0) * rot_x(row.alpha)
                }
                DhConvention::Modified => {
                    rot_x(row.alpha) * trans(row.a, 0.0) * rot_z(qi) * trans(0.0, row.d)
                }
            };
            pose *= link;
        }
        pose * trans(0.0, self.flange_d)
    }

    /// The same pose as a homogeneous matrix.
    pub fn forward_matrix(&self, q: &[f64]) -> Matrix4<f64> {
        self.forward(q).to_homogeneous()
    }
}

/// Rotation matrix from MuJoCo's row-major 3×3 `xmat`.
pub fn rotation_from_row_major(m: &[f64]) -> Rotation3<f64> {
    Rotation3::from_matrix_unchecked(nalgebra::Matrix3::from_row_slice(&m[..9]))
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::f64::consts::FRAC_PI_2;

    #[test]
    fn ur5e_zero_pose_is_stretched_along_minus_x() {
        // At q = 0 UR's DH puts the flange at x = a2 + a3, y = -(d4 + d6)... checked against
        // UR's own published zero pose: (-0.8172, -0.2329, 0.0628) for the UR5e.
        let ur = DhTable {
            convention: DhConvention::Standard,
            rows: vec![
                DhRow {
                    a: 0.0,
                    d: 0.1625,
                    alpha: FRAC_PI_2,
                },
                DhRow {
                    a: -0.425,
                    d: 0.0,
                    alpha: 0.0,
                },
                DhRow {
                    a: -0.3922,
                    d: 0.0,
                    alpha: 0.0,
                },
                DhRow {
                    a: 0.0,
                    d: 0.1333,
                    alpha: FRAC_PI_2,
                },
                DhRow {
                    a: 0.0,
                    d: 0.0997,
                    alpha: -FRAC_PI_2,
                },
                DhRow {
                    a: 0.0,
                    d: 0.0996,
                    alpha: 0.0,
                },
            ],
            flange_d: 0.0,
        };
        let p = ur.forward(&[0.0; 6]).translation.vector;
        assert!(
            (p - Vector3::new(-0.8172, -0.2329, 0.0628)).norm() < 1e-4,
            "{p}"
        );
    }
}
