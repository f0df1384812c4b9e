//! TEMPORARY: prints the gradient-step median (until `pegrl bench` is wired in).
fn main() {
    let n: usize = std::env::args()
        .nth(1)
        .and_then(|s| s.parse().ok())
        .unwrap_or(100);
    match pegrl::sac::bench::gradient_step_median(n) {
        Ok(d) => println!(
            "gradient step median over {n}: {:.3} ms",
            d.as_secs_f64() * 1e3
        ),
        Err(e) => eprintln!("{e}"),
    }
}
