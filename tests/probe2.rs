use pegrl::config::TaskConfig;
use pegrl::sim::PegInHoleEnv;
use pegrl::Environment;

#[test]
fn probe2() {
    let task = TaskConfig::load(&TaskConfig::default_path()).unwrap();
    for robot in ["ur5e", "panda"] {
        let mut env = PegInHoleEnv::by_name(robot, task.clone()).unwrap();
        env.reset_eval(0).unwrap();
        eprintln!("{robot} start tip {:.4?}", env.tip().as_slice());
        for k in 0..12 {
            let mut a = [0.0f32; 9];
            if k >= 4 { a[0] = 1.0; }
            for i in 3..6 { a[i] = -0.4; }
            let s = env.step(&a);
            let r = env.physics().peg_rotation();
            eprintln!("{robot} k{k} tip {:.4?} zaxis {:.3?} F {:.2?} out {:?}", env.tip().as_slice(), [r[(0,2)], r[(1,2)], r[(2,2)]], env.force().as_slice(), s.outcome);
            if s.outcome.is_some() { break; }
        }
    }
}
