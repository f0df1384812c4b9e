use pegrl::config::TaskConfig;
use pegrl::sim::PegInHoleEnv;
use pegrl::sim::scripted::ScriptedPolicy;
use pegrl::{Environment, Policy};

#[test]
fn probe2() {
    let task = TaskConfig::load(&TaskConfig::default_path()).unwrap();
    let robot = std::env::var("ROBOT").unwrap_or("panda".into());
    let ep: usize = std::env::var("EP").map(|s| s.parse().unwrap()).unwrap_or(0);
    let mut env = PegInHoleEnv::by_name(&robot, task.clone()).unwrap();
    let mut pol = ScriptedPolicy::spiral(&task);
    let mut obs = env.reset_eval(ep).unwrap();
    pol.begin_episode();
    eprintln!("goal {:.5?}", env.given_goal().as_slice());
    loop {
        let a = pol.act(&obs);
        let s = env.step(&a);
        eprintln!("{robot} k{} tip {:.5?} F {:.2?} a {:.2?} peak {:.1} ncon {}", env.stats().steps, env.tip().as_slice(), env.force().as_slice(), &a[..3], s.peak_force, env.physics().contacts());
        obs = s.observation;
        if s.outcome.is_some() { eprintln!("{:?}", s.outcome); break; }
    }
}
