//! Damped-least-squares inverse kinematics on a 6×n Jacobian (MuJoCo's site Jacobian).
//!
//! Pure math: given the Jacobian, the pose error and the joint state, one DLS step
//! Δq = Jᵀ(JJᵀ + λ²I)⁻¹ e, plus a null-space pull toward home for redundant arms
//! (Nakamura; see Buss, "Introduction to Inverse Kinematics with Jacobian Transpose,
//! Pseudoinverse and Damped Least Squares methods", 2004, §5). Joint limits are applied by
//! clamping the result.

use nalgebra::{DMatrix, DVector, Matrix3, Vector3, Vector6};

/// Orientation error that rotates `current` toward `desired` (world frame, rad):
/// ½ Σ_i c_i × d_i over the columns (small-angle axis·angle).
pub fn orientation_error(current: &Matrix3<f64>, desired: &Matrix3<f64>) -> Vector3<f64> {
    let mut e = Vector3::zeros();
    for i in 0..3 {
        e += current.column(i).cross(&desired.column(i));
    }
    0.5 * e
}

/// One DLS step. `jacobian` is 6×n (linear rows first), `error` = [position; orientation].
pub fn dls_step(
    jacobian: &DMatrix<f64>,
    error: &Vector6<f64>,
    damping: f64,
    q: &[f64],
    q_home: &[f64],
    nullspace_gain: f64,
) -> DVector<f64> {
    let n = jacobian.ncols();
    let jt = jacobian.transpose();
    let mut jjt = jacobian * &jt;
    for i in 0..6 {
        jjt[(i, i)] += damping * damping;
    }
    let e = DVector::from_column_slice(error.as_slice());
    // JJᵀ + λ²I is symmetric positive definite for λ > 0; only a non-finite Jacobian (an
    // unstable simulation, detected by the caller) can make it fail: then do not move.
    let Some(chol) = jjt.cholesky() else {
        return DVector::zeros(n);
    };
    let mut dq = &jt * chol.solve(&e);
    if nullspace_gain > 0.0 {
        let pull = DVector::from_fn(n, |i, _| nullspace_gain * (q_home[i] - q[i]));
        // (I − J⁺J) pull, with the damped pseudo-inverse J⁺ = Jᵀ(JJᵀ + λ²I)⁻¹.
        let j_pull = jacobian * &pull;
        dq += &pull - &jt * chol.solve(&j_pull);
    }
    dq
}

/// Clamp joint angles into their ranges.
pub fn clamp_to_limits(q: &mut [f64], ranges: &[[f64; 2]]) {
    for (v, r) in q.iter_mut().zip(ranges) {
        *v = v.clamp(r[0], r[1]);
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use nalgebra::Rotation3;

    #[test]
    fn orientation_error_is_axis_angle_for_small_rotations() {
        let r = Rotation3::from_axis_angle(&Vector3::y_axis(), 0.01).into_inner();
        let e = orientation_error(&Matrix3::identity(), &r);
        assert!((e - Vector3::new(0.0, 0.01, 0.0)).norm() < 1e-6, "{e}");
    }

    #[test]
    fn dls_solves_a_well_conditioned_square_system() {
        let j = DMatrix::<f64>::identity(6, 6) * 2.0;
        let e = Vector6::new(0.1, -0.2, 0.3, 0.0, 0.01, 0.0);
        let dq = dls_step(&j, &e, 1e-6, &[0.0; 6], &[0.0; 6], 0.0);
        for i in 0..6 {
            assert!((dq[i] - e[i] / 2.0).abs() < 1e-9);
        }
    }

    #[test]
    fn nullspace_pull_does_not_move_the_task() {
        // 6×7: the seventh joint is redundant with the first.
        let mut j = DMatrix::<f64>::zeros(6, 7);
        for i in 0..6 {
            j[(i, i)] = 1.0;
        }
        j[(0, 6)] = 1.0;
        let e = Vector6::zeros();
        let q = [0.0; 7];
        let home = [0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 1.0];
        let dq = dls_step(&j, &e, 1e-4, &q, &home, 0.5);
        let task_motion = &j * &dq;
        assert!(
            task_motion.norm() < 1e-6,
            "task moved by {}",
            task_motion.norm()
        );
        assert!(dq[6] > 0.1, "redundant joint pulled toward home: {}", dq[6]);
    }

    #[test]
    fn clamp_respects_ranges() {
        let mut q = [3.0, -3.0];
        clamp_to_limits(&mut q, &[[-1.0, 1.0], [-2.0, 2.0]]);
        assert_eq!(q, [1.0, -2.0]);
    }
}
