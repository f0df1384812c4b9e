use nalgebra::Vector3;
use pegrl::config::TaskConfig;
use pegrl::sim::PegInHoleEnv;
use pegrl::{Environment};

#[test]
fn probe() {
    let task = TaskConfig::load(&TaskConfig::default_path()).unwrap();
    for robot in ["ur5e", "panda"] {
        let mut env = PegInHoleEnv::by_name(robot, task.clone()).unwrap();
        for &(x, y) in &[(-0.025, 0.0), (0.025, 0.0), (0.0, -0.025), (0.0, 0.025), (-0.025, -0.025)] {
            let start = pegrl::config::EpisodeStart { tip: [x, y, 0.004], goal_error: [0.0, 0.0] };
            env.reset_to_start(&start).unwrap();
            let mut out = None;
            for _ in 0..30 {
                let s = env.step(&[0.0, 0.0, -0.3, 0.0, 0.0, 0.0, -1.0, -1.0, -1.0]);
                if s.outcome.is_some() { out = s.outcome; break; }
            }
            eprintln!("{robot} ({x},{y}): outcome {:?} tip {:.4?} F {:.2?} peak {:.1}", out, env.tip().as_slice(), env.force().as_slice(), env.stats().peak_force);
        }
    }
}
