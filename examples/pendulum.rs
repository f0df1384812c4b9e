//! TEMPORARY: `cargo run --release --example pendulum -- STEPS SEED [EPISODES] [OUTDIR]`
//! runs the RL Zoo Pendulum benchmark and prints its JSON report (until the CLI wires it in).
fn main() {
    let a: Vec<String> = std::env::args().collect();
    let steps = a.get(1).and_then(|s| s.parse().ok()).unwrap_or(20_000);
    let seed = a.get(2).and_then(|s| s.parse().ok()).unwrap_or(0);
    let episodes = a.get(3).and_then(|s| s.parse().ok()).unwrap_or(10);
    let out = a.get(4).map(std::path::PathBuf::from);
    match pegrl::classic::pendulum_benchmark_with(steps, seed, episodes, out.as_deref(), false) {
        Ok(r) => println!(
            "steps {} seed {} eval mean {:.1} ± {:.1} over {} episodes, {:.0} s\n{}",
            r.steps,
            r.seed,
            r.eval.mean_return,
            r.eval.std_return,
            r.eval.episodes,
            r.wall_seconds,
            serde_json::to_string(&r).unwrap_or_default()
        ),
        Err(e) => eprintln!("{e}"),
    }
}
