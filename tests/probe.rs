use pegrl::config::TaskConfig;
use pegrl::sim::PegInHoleEnv;
use pegrl::sim::scripted::ScriptedPolicy;
use pegrl::{Environment, Policy};

#[test]
fn probe() {
    let task = TaskConfig::load(&TaskConfig::default_path()).unwrap();
    for robot in ["ur5e", "panda"] {
        let mut env = PegInHoleEnv::by_name(robot, task.clone()).unwrap();
        let mut pol = ScriptedPolicy::spiral(&task);
        let mut succ = 0;
        let mut steps = 0;
        for i in 0..10 {
            let mut obs = env.reset_eval(i).unwrap();
            pol.begin_episode();
            loop {
                let a = pol.act(&obs);
                let s = env.step(&a);
                if i == 0 && env.stats().steps % 5 == 0 {
                    eprintln!("{robot} step {} tip {:.4?} F {:.2?} a {:.2?}", env.stats().steps, env.tip().as_slice(), env.force().as_slice(), &a[..3]);
                }
                obs = s.observation;
                if let Some(o) = s.outcome {
                    eprintln!("{robot} ep {i}: {:?} steps {} peak {:.1}", o, env.stats().steps, env.stats().peak_force);
                    if o == pegrl::Outcome::Success { succ += 1; steps += env.stats().steps; }
                    break;
                }
            }
        }
        eprintln!("{robot}: {succ}/10 mean steps {}", steps as f64 / succ.max(1) as f64);
    }
}
