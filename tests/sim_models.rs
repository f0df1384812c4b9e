//! The MJCF models against their official DH tables, and the scene they are placed in.

use pegrl::config::{RobotProfile, TaskConfig};
use pegrl::sim::physics::Physics;
use rand::{Rng, SeedableRng, rngs::StdRng};

pub fn task() -> TaskConfig {
    TaskConfig::load(&TaskConfig::default_path()).unwrap()
}

/// Flange pose of the simulated arm vs the DH table, at many random configurations: the base
/// transform is identity (mount at the origin, yaw 0), the tip offset is the peg length.
fn check_fk_against_dh(robot: &str) {
    let profile = RobotProfile::by_name(robot).unwrap();
    let task = task();
    let mut physics = Physics::new(&profile, &task).unwrap();
    let mut rng = StdRng::seed_from_u64(7);
    let ranges: Vec<[f64; 2]> = physics.joint_range().to_vec();
    let mut worst = 0.0f64;
    for _ in 0..200 {
        let q: Vec<f64> = ranges.iter().map(|r| rng.gen_range(r[0]..r[1])).collect();
        physics.set_joint_positions(&q);
        let dh = profile.dh.forward(&q);
        // The tip site sits `peg.length` along the flange z axis.
        let dh_tip = dh * nalgebra::Point3::new(0.0, 0.0, task.peg.length);
        let tip = physics.tip_position();
        let err_pos = (tip - dh_tip.coords).norm();
        let err_rot =
            (physics.peg_rotation() - dh.rotation.to_rotation_matrix().into_inner()).norm();
        worst = worst.max(err_pos);
        assert!(err_pos < 1e-3, "{robot} q={q:?}: tip off by {err_pos} m");
        assert!(
            err_rot < 1e-6,
            "{robot} q={q:?}: orientation off by {err_rot}"
        );
    }
    eprintln!("{robot}: worst FK error {worst:.2e} m over 200 configurations");
}

#[test]
fn ur5e_forward_kinematics_matches_dh_table() {
    check_fk_against_dh("ur5e");
}

#[test]
fn panda_forward_kinematics_matches_dh_table() {
    check_fk_against_dh("panda");
}

#[test]
fn models_compile_and_hold_home_for_a_second_without_warnings() {
    for robot in ["ur5e", "panda"] {
        let profile = RobotProfile::by_name(robot).unwrap();
        let mut physics = Physics::new(&profile, &task()).unwrap();
        physics.reset_to(&profile.home);
        let steps = (1.0 / physics.timestep()).round() as usize;
        physics.bare_steps(steps);
        assert!(!physics.unstable(), "{robot}: warnings or NaN after 1 s");
        let q = physics.joint_positions();
        let drift: f64 = q
            .iter()
            .zip(&profile.home)
            .map(|(a, b)| (a - b).abs())
            .fold(0.0, f64::max);
        assert!(
            drift < 1e-3,
            "{robot}: servos let home drift by {drift} rad"
        );
    }
}

/// The peg's cylinder against one wall box of the hole, at the pose (to the last digit) of a
/// 3,000 N spike recorded deep in the hole: the peg 0.5 mm off the axis, touching the wall.
/// MuJoCo's native CCD with multi-contact reports a 20 mm penetration there; the scene's flags
/// report the touch it is.
#[test]
fn a_peg_touching_a_wall_box_gets_no_phantom_penetration() {
    use mujoco_rs::prelude::*;
    use pegrl::sim::scene::COLLISION_FLAGS;
    let deepest = |flags: &str| -> f64 {
        let xml = format!(
            r#"<mujoco><option><flag {flags}/></option><worldbody>
<geom type="box" size="0.01 0.004015401176415573 0.015" pos="0.43550431098567577 0.11449568901432423 0.065" quat="0.3826834323650899 0.0 0.0 0.9238795325112867"/>
<body pos="0.44963669967896264 0.10034134976798521 0.10252514956343611" quat="-9.938934567246593e-05 -0.6906354258289373 0.7232030823251502 2.0669842578638376e-05">
<freejoint/><geom type="cylinder" size="0.01 0.039875"/></body></worldbody></mujoco>"#
        );
        let model = MjModel::from_xml_string(&xml).unwrap();
        let mut data = MjData::new(&model);
        data.forward();
        assert!(
            !data.contact().is_empty(),
            "{flags}: the peg touches the wall"
        );
        data.contact().iter().map(|c| c.dist).fold(0.0, f64::min)
    };
    let native = deepest(r#"multiccd="enable""#);
    assert!(
        native < -0.019,
        "the pose reproduces the phantom: {native} m"
    );
    let scene = deepest(COLLISION_FLAGS);
    assert!(
        scene > -1e-6,
        "{COLLISION_FLAGS}: deepest contact {scene} m"
    );
}
