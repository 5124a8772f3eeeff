//! The comparison's statistics: mean and standard error, the one-way ANOVA of completion
//! times, the 70 % bar Normal Speed must clear, failures counted by cause, and the choice of a
//! smoothing width on validation scenes.

use statrs::distribution::{ContinuousCDF, FisherSnedecor};

use crate::rollouts::Evaluated;

/// Failures counted by cause, the most frequent first: (cause, count).
pub fn count_failures(failures: &[String]) -> Vec<(String, usize)> {
    let mut by_cause = std::collections::BTreeMap::new();
    for failure in failures {
        *by_cause.entry(failure.clone()).or_insert(0) += 1;
    }
    let mut counts: Vec<(String, usize)> = by_cause.into_iter().collect();
    counts.sort_by_key(|(_, n)| std::cmp::Reverse(*n)); // stable: ties stay in alphabetical order
    counts
}

pub fn mean_se(values: &[f64]) -> (f64, f64) {
    if values.is_empty() {
        return (f64::NAN, f64::NAN);
    }
    let n = values.len() as f64;
    let mean = values.iter().sum::<f64>() / n;
    if values.len() < 2 {
        return (mean, f64::NAN); // one value has no standard error
    }
    let var = values.iter().map(|v| (v - mean).powi(2)).sum::<f64>() / (n - 1.0);
    (mean, (var / n).sqrt())
}

/// Whether Normal Speed's `successes` of `rollouts` reach the 70 % that makes a comparison
/// meaningful, counted in whole rollouts (a mean of per-seed rates may fall a rounding short).
pub fn clears_the_bar(successes: usize, rollouts: usize) -> bool {
    rollouts > 0 && successes * 10 >= rollouts * 7
}

/// One-way ANOVA of two groups: (F, p).
pub fn anova(a: &[f64], b: &[f64]) -> Option<(f64, f64)> {
    if a.len() < 2 || b.len() < 2 {
        return None;
    }
    let all: Vec<f64> = a.iter().chain(b).copied().collect();
    let grand = all.iter().sum::<f64>() / all.len() as f64;
    let mean = |g: &[f64]| g.iter().sum::<f64>() / g.len() as f64;
    let between: f64 = [a, b].iter().map(|g| g.len() as f64 * (mean(g) - grand).powi(2)).sum();
    let within: f64 = [a, b]
        .iter()
        .map(|g| {
            let m = mean(g);
            g.iter().map(|v| (v - m).powi(2)).sum::<f64>()
        })
        .sum();
    let (df1, df2) = (1.0, (all.len() - 2) as f64);
    if within <= 0.0 {
        return None;
    }
    let f = (between / df1) / (within / df2);
    // The survival function keeps its precision where 1 − cdf would round to 0.
    let p = FisherSnedecor::new(df1, df2).ok()?.sf(f);
    Some((f, p))
}

/// The lead of the most successful width over the next, in validation successes, when it is
/// within one standard error of a difference of two success counts at their pooled rate —
/// then more validation scenes are needed to tell the widths apart.
pub fn lead_within_chance(validated: &[(f64, Evaluated)]) -> Option<usize> {
    let mut successes: Vec<usize> = validated.iter().map(|(_, e)| e.successes).collect();
    successes.sort_unstable_by(|a, b| b.cmp(a));
    let [best, next, ..] = successes[..] else { return None };
    let n = validated[0].1.rollouts.max(1) as f64;
    let rate = (best + next) as f64 / (2.0 * n);
    let spread = (2.0 * n * rate * (1.0 - rate)).sqrt();
    ((best - next) as f64 <= spread).then_some(best - next)
}

/// The smoothing width a policy is evaluated at, of `validated` (each width with its
/// validation rollouts): the most successes, then the shortest mean completion time, then the
/// first listed.
pub fn choose_smoothing(validated: &[(f64, Evaluated)]) -> f64 {
    let mean_time = |e: &Evaluated| mean_se(&e.times_s).0;
    let mut best = &validated[0];
    for candidate in &validated[1..] {
        let (c, b) = (&candidate.1, &best.1);
        if c.successes > b.successes || c.successes == b.successes && c.successes > 0 && mean_time(c) < mean_time(b) {
            best = candidate;
        }
    }
    best.0
}
