//! Which validated agent a run keeps as `<out>.best.mpk`: pure rule, no I/O.
//!
//! Validation success within [`TOLERANCE_PCT`] of the run's best counts as a tie, and among
//! ties the agent with the fewest mean validation steps is kept. On 200 starts the standard
//! error of the difference of two validations at 95–98 % success is 1.4–2.2 points, so a
//! strict "most successes" ranking let three episodes in 200 pick an agent 7.6 steps slower
//! (docs/experiments.md, 2026-12-18). Validations without a success tie only among themselves,
//! ranked by fewer collisions, then fewer steps: a run that never inserts keeps the agent that
//! crashes least, not the one that crashes soonest.
//!
//! With a steps tolerance (the recipe's `pick_gentlest_within`), agents within that many mean
//! validation steps of the fastest eligible one tie too, and the one with the lowest mean peak
//! contact force is kept: by fewest steps alone a fine-tune kept an agent at 12.2 N whose
//! run ended at 7.5 N, and its front held two agents 2 steps apart (docs/experiments.md,
//! 2026-12-24).
//!
//! Online, the rule needs every agent that could still be the pick once a later validation
//! raises the best: the [`Front`] keeps those not dominated (another has at least the success
//! and at most the steps, and with a steps tolerance at most the force).

use serde::{Deserialize, Serialize};

/// Validation success points within which two agents count as equally reliable.
pub const TOLERANCE_PCT: f64 = 2.0;

/// One validation of the run's agent at `step`.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Validation {
    pub step: u64,
    pub success_pct: f64,
    pub mean_steps: f64,
    /// Absent in records written before collisions counted.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub collisions: Option<usize>,
    /// Mean over the validation episodes of each one's peak contact force, N. Absent in
    /// records written before it counted; such an agent ranks as the hardest pressing.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub mean_peak_force: Option<f64>,
}

impl Validation {
    fn force(&self) -> f64 {
        self.mean_peak_force.unwrap_or(f64::INFINITY)
    }
}

/// The agents a run keeps while it trains; the pick is one of them. The run's best validation
/// success is always a member's: nothing with less success dominates it.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
pub struct Front {
    /// Mean validation steps within which the gentler agent is kept (0: the fewest steps).
    #[serde(default, skip_serializing_if = "is_zero")]
    pub gentlest_within: f64,
    pub members: Vec<Validation>,
}

fn is_zero(v: &f64) -> bool {
    *v == 0.0
}

/// What an offer changed: whether the new agent must be kept, and which kept ones go.
#[derive(Debug, Default, PartialEq)]
pub struct Offer {
    pub keep_new: bool,
    pub dropped: Vec<u64>,
}

/// Among agents of a run without a success: fewer collisions, then fewer steps, then earlier.
fn crashes_less(a: &Validation, b: &Validation) -> std::cmp::Ordering {
    let collisions = match (a.collisions, b.collisions) {
        (Some(x), Some(y)) => x.cmp(&y),
        _ => std::cmp::Ordering::Equal,
    };
    collisions.then(fewer_steps_then_earlier(a, b))
}

fn fewer_steps_then_earlier(a: &Validation, b: &Validation) -> std::cmp::Ordering {
    a.mean_steps
        .total_cmp(&b.mean_steps)
        .then(a.step.cmp(&b.step))
}

/// Among agents within the steps tolerance: lower force, then fewer steps, then earlier.
fn gentler_then_faster(a: &Validation, b: &Validation) -> std::cmp::Ordering {
    a.force()
        .total_cmp(&b.force())
        .then(a.mean_steps.total_cmp(&b.mean_steps))
        .then(a.step.cmp(&b.step))
}

fn eligible(best: f64, v: &Validation) -> bool {
    best <= 0.0 || (v.success_pct > 0.0 && v.success_pct >= best - TOLERANCE_PCT)
}

impl Front {
    /// An empty front whose pick keeps the gentlest agent within `gentlest_within` steps.
    pub fn new(gentlest_within: f64) -> Self {
        Self {
            gentlest_within,
            members: Vec::new(),
        }
    }

    /// A front holding one earlier record (a run resumed from before fronts were kept).
    pub fn of(v: Validation) -> Self {
        Self {
            gentlest_within: 0.0,
            members: vec![v],
        }
    }

    /// Whether `a` makes `b` useless: whenever `b` is eligible `a` is, and `a` ranks first.
    fn dominates(&self, best: f64, a: &Validation, b: &Validation) -> bool {
        if best <= 0.0 {
            return crashes_less(a, b).is_le();
        }
        let faster = a.success_pct >= b.success_pct && fewer_steps_then_earlier(a, b).is_le();
        if self.gentlest_within == 0.0 {
            return faster;
        }
        faster && gentler_then_faster(a, b).is_le()
    }

    /// Best validation success seen in the run.
    pub fn best_success_pct(&self) -> f64 {
        self.members
            .iter()
            .map(|m| m.success_pct)
            .fold(0.0, f64::max)
    }

    /// Take the validation `v` of the agent at `v.step` into account.
    pub fn offer(&mut self, v: Validation) -> Offer {
        let best = self.best_success_pct().max(v.success_pct);
        let mut offer = Offer::default();
        let old = std::mem::take(&mut self.members);
        let keep_new = eligible(best, &v) && !old.iter().any(|m| self.dominates(best, m, &v));
        for m in old {
            if eligible(best, &m) && !(keep_new && self.dominates(best, &v, &m)) {
                self.members.push(m);
            } else {
                offer.dropped.push(m.step);
            }
        }
        if keep_new {
            self.members.push(v);
            offer.keep_new = true;
        }
        offer
    }

    /// The agent the run keeps: fewest steps among the eligible, earlier on a tie; with a
    /// steps tolerance, the gentlest of those within it of the fewest.
    pub fn pick(&self) -> Option<&Validation> {
        if self.best_success_pct() <= 0.0 {
            return self.members.iter().min_by(|a, b| crashes_less(a, b));
        }
        let fastest = self
            .members
            .iter()
            .min_by(|a, b| fewer_steps_then_earlier(a, b))?;
        if self.gentlest_within == 0.0 {
            return Some(fastest);
        }
        let within = fastest.mean_steps + self.gentlest_within;
        self.members
            .iter()
            .filter(|m| m.mean_steps <= within)
            .min_by(|a, b| gentler_then_faster(a, b))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn v(step: u64, success_pct: f64, mean_steps: f64, collisions: usize) -> Validation {
        Validation {
            step,
            success_pct,
            mean_steps,
            collisions: Some(collisions),
            mean_peak_force: None,
        }
    }

    /// A validation with its mean peak force, N.
    fn vf(step: u64, success_pct: f64, mean_steps: f64, force: f64) -> Validation {
        Validation {
            mean_peak_force: Some(force),
            ..v(step, success_pct, mean_steps, 0)
        }
    }

    fn run(vals: &[Validation]) -> Front {
        run_within(0.0, vals)
    }

    fn run_within(gentlest_within: f64, vals: &[Validation]) -> Front {
        let mut f = Front::new(gentlest_within);
        for &x in vals {
            f.offer(x);
        }
        f
    }

    /// The rule applied to every validation of a run at once, as the front must reproduce.
    fn pick_of_all(gentlest_within: f64, vals: &[Validation]) -> Option<u64> {
        let best = vals.iter().map(|m| m.success_pct).fold(0.0, f64::max);
        let all: Vec<Validation> = vals.iter().copied().filter(|m| eligible(best, m)).collect();
        if best <= 0.0 {
            return all.iter().min_by(|a, b| crashes_less(a, b)).map(|p| p.step);
        }
        let fastest = all.iter().min_by(|a, b| fewer_steps_then_earlier(a, b))?;
        if gentlest_within == 0.0 {
            return Some(fastest.step);
        }
        let p = all
            .iter()
            .filter(|m| m.mean_steps <= fastest.mean_steps + gentlest_within)
            .min_by(|a, b| gentler_then_faster(a, b));
        p.map(|p| p.step)
    }

    #[test]
    fn the_gentlest_agent_within_the_steps_tolerance_is_kept() {
        // Illustrative: a fast agent that presses hard, gentler ones up to 4.9 steps slower.
        let vals = [
            vf(107, 98.0, 52.4, 9.0),
            vf(115, 97.5, 50.4, 12.2),
            vf(118, 97.5, 51.9, 7.5),
            vf(120, 97.0, 55.3, 6.0), // gentlest, but 4.9 steps slower than the fastest
        ];
        assert_eq!(run(&vals).pick().map(|p| p.step), Some(115));
        let f = run_within(2.0, &vals);
        assert_eq!(f.pick().map(|p| p.step), Some(118));
        // Without the tolerance the slower, gentler agents are not worth keeping.
        assert_eq!(run(&vals).members.len(), 2);
        assert_eq!(f.members.len(), 4);
    }

    #[test]
    fn the_front_gives_the_pick_of_all_validations_at_once() {
        // A small linear congruential generator: coarse values, so ties of every kind occur.
        let mut state: u64 = 12345;
        let mut draw = |n: u64| {
            state = state
                .wrapping_mul(6364136223846793005)
                .wrapping_add(1442695040888963407);
            (state >> 33) % n
        };
        for run_no in 0..2000 {
            let within = [0.0, 1.0, 2.5][run_no % 3];
            let len = 1 + draw(12) as usize;
            let vals: Vec<Validation> = (0..len as u64)
                .map(|i| {
                    let success = if run_no % 5 == 0 {
                        0.0
                    } else {
                        90.0 + draw(9) as f64
                    };
                    Validation {
                        step: i,
                        success_pct: success,
                        mean_steps: 50.0 + draw(8) as f64 * 0.5,
                        collisions: Some(draw(3) as usize),
                        mean_peak_force: (draw(6) > 0).then(|| 5.0 + draw(4) as f64),
                    }
                })
                .collect();
            let f = run_within(within, &vals);
            assert_eq!(
                f.pick().map(|p| p.step),
                pick_of_all(within, &vals),
                "{vals:?}, within {within}"
            );
        }
    }

    #[test]
    fn success_within_the_tolerance_ties_and_fewer_steps_win() {
        // The full-disk Panda run's validations around its best (docs/experiments.md).
        let f = run(&[
            v(190, 96.0, 60.0, 1),
            v(195, 98.0, 67.6, 0),
            v(205, 96.5, 51.9, 2),
            v(210, 95.5, 50.0, 0),
        ]);
        assert_eq!(f.pick().map(|p| p.step), Some(205));
        assert_eq!(f.best_success_pct(), 98.0);
    }

    #[test]
    fn a_higher_best_later_drops_agents_it_leaves_out_of_the_tolerance() {
        let mut f = run(&[v(10, 90.0, 40.0, 0), v(20, 91.0, 60.0, 0)]);
        assert_eq!(f.pick().map(|p| p.step), Some(10));
        let offer = f.offer(v(30, 93.0, 70.0, 0));
        assert!(offer.keep_new);
        assert_eq!(offer.dropped, vec![10]);
        // 91 % is still within 2 points of 93 %, and faster than the new best.
        assert_eq!(f.pick().map(|p| p.step), Some(20));
        f.offer(v(40, 99.0, 80.0, 0));
        assert_eq!(f.pick().map(|p| p.step), Some(40));
        assert_eq!(f.members.len(), 1);
    }

    #[test]
    fn the_front_keeps_only_agents_that_could_still_be_picked() {
        let mut f = run(&[v(10, 95.0, 50.0, 0), v(20, 96.0, 55.0, 0)]);
        // Dominated on arrival: less success and more steps than the one at step 10.
        let offer = f.offer(v(30, 94.5, 58.0, 0));
        assert_eq!(offer, Offer::default());
        // Dominates both: kept, they go.
        let offer = f.offer(v(40, 96.0, 49.0, 3));
        assert!(offer.keep_new);
        assert_eq!(offer.dropped, vec![10, 20]);
        assert_eq!(f.members, vec![v(40, 96.0, 49.0, 3)]);
    }

    #[test]
    fn a_run_that_never_inserts_keeps_the_agent_that_crashes_least() {
        let f = run(&[
            v(10, 0.0, 20.0, 40),
            v(20, 0.0, 200.0, 2),
            v(30, 0.0, 150.0, 2),
        ]);
        assert_eq!(f.pick().map(|p| p.step), Some(30));
        assert_eq!(f.members.len(), 1);
        // The first success ends the zero-success ranking; zero-success agents never tie.
        let mut f = f;
        let offer = f.offer(v(40, 1.0, 199.0, 30));
        assert_eq!(offer.dropped, vec![30]);
        assert_eq!(f.pick().map(|p| p.step), Some(40));
    }

    #[test]
    fn an_equal_agent_later_does_not_replace_the_earlier() {
        let f = run(&[v(10, 97.0, 50.0, 0), v(20, 97.0, 50.0, 0)]);
        assert_eq!(f.members.len(), 1);
        assert_eq!(f.pick().map(|p| p.step), Some(10));
    }
}
