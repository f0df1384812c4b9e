use pegrl::config::TaskConfig;
use pegrl::sim::PegInHoleEnv;
use pegrl::sim::scripted::ScriptedPolicy;
use pegrl::{Environment, Policy};

#[test]
fn probe() {
    let task = TaskConfig::load(&TaskConfig::default_path()).unwrap();
    for robot in ["ur5e", "panda"] {
        let mut env = PegInHoleEnv::by_name(robot, task.clone()).unwrap();
        for (name, mut pol) in [("spiral", ScriptedPolicy::spiral(&task)), ("straight", ScriptedPolicy::straight(&task))] {
        let mut succ = 0;
        let mut steps = 0;
        let mut outcomes = std::collections::BTreeMap::new();
        let mut peak: f64 = 0.0;
        let t0 = std::time::Instant::now();
        let mut total = 0;
        for i in 0..100 {
            let mut obs = env.reset_eval(i).unwrap();
            pol.begin_episode();
            loop {
                let a = pol.act(&obs);
                let s = env.step(&a);
                obs = s.observation;
                total += 1;
                if let Some(o) = s.outcome {
                    *outcomes.entry(format!("{o:?}")).or_insert(0) += 1;
                    peak = peak.max(env.stats().peak_force);
                    if o == pegrl::Outcome::Success { succ += 1; steps += env.stats().steps; }
                    break;
                }
            }
        }
        eprintln!("{robot} {name}: {succ}/100 mean steps {:.1} {:?} peak {peak:.1} {:.0} steps/s", steps as f64 / succ.max(1) as f64, outcomes, total as f64 / t0.elapsed().as_secs_f64());
        }
    }
}
