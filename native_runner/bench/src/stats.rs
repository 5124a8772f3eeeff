//! The comparison's statistics: mean and standard error, the one-way ANOVA of completion
//! times, Fisher's exact test of success counts, the 70 % bar Normal Speed must clear, failures counted by cause, and the choice of a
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
    anova_groups(&[a, b])
}

/// One-way ANOVA over `groups` (each at least two values, at least two groups): (F, p).
pub fn anova_groups(groups: &[&[f64]]) -> Option<(f64, f64)> {
    if groups.len() < 2 || groups.iter().any(|g| g.len() < 2) {
        return None;
    }
    let n: usize = groups.iter().map(|g| g.len()).sum();
    let grand = groups.iter().flat_map(|g| g.iter()).sum::<f64>() / n as f64;
    let mean = |g: &[f64]| g.iter().sum::<f64>() / g.len() as f64;
    let between: f64 = groups.iter().map(|g| g.len() as f64 * (mean(g) - grand).powi(2)).sum();
    let within: f64 = groups
        .iter()
        .map(|g| {
            let m = mean(g);
            g.iter().map(|v| (v - m).powi(2)).sum::<f64>()
        })
        .sum();
    let (df1, df2) = ((groups.len() - 1) as f64, (n - groups.len()) as f64);
    if within <= 0.0 {
        return None;
    }
    let f = (between / df1) / (within / df2);
    // The survival function keeps its precision where 1 − cdf would round to 0.
    let p = FisherSnedecor::new(df1, df2).ok()?.sf(f);
    Some((f, p))
}

/// Fisher's exact test, two-sided, of successes `a` of `n_a` against `b` of `n_b`: the
/// probability, under equal success rates and the observed totals, of a table at most as
/// likely as the observed one (as scipy.stats.fisher_exact computes it).
pub fn fisher_exact(a: usize, n_a: usize, b: usize, n_b: usize) -> Option<f64> {
    if a > n_a || b > n_b || n_a == 0 || n_b == 0 {
        return None;
    }
    let successes = a + b;
    let ln_choose = |n: usize, k: usize| ln_factorial(n) - ln_factorial(k) - ln_factorial(n - k);
    // The hypergeometric log-probability of `x` successes in the first group.
    let ln_p = |x: usize| ln_choose(n_a, x) + ln_choose(n_b, successes - x) - ln_choose(n_a + n_b, successes);
    let observed = ln_p(a);
    let lowest = successes.saturating_sub(n_b);
    let highest = successes.min(n_a);
    // Tables within a relative 1e-7 of the observed probability count as equally likely.
    let p: f64 = (lowest..=highest).map(ln_p).filter(|&l| l <= observed + 1e-7).map(f64::exp).sum();
    Some(p.min(1.0))
}

fn ln_factorial(n: usize) -> f64 {
    (2..=n).map(|k| (k as f64).ln()).sum()
}

/// The lead of the most successful setting (a smoothing width, a guidance weight) over the
/// next, in validation successes, when it is within one standard error of a difference of two
/// success counts at their pooled rate — then more validation scenes are needed to tell the
/// settings apart.
pub fn lead_within_chance<T>(validated: &[(T, Evaluated)]) -> Option<usize> {
    let mut successes: Vec<usize> = validated.iter().map(|(_, e)| e.successes).collect();
    successes.sort_unstable_by(|a, b| b.cmp(a));
    let [best, next, ..] = successes[..] else { return None };
    let n = validated[0].1.rollouts.max(1) as f64;
    let rate = (best + next) as f64 / (2.0 * n);
    let spread = (2.0 * n * rate * (1.0 - rate)).sqrt();
    ((best - next) as f64 <= spread).then_some(best - next)
}

/// The setting a policy is evaluated at, of `validated` (each setting with its validation
/// rollouts): the most successes, then the shortest mean completion time, then the first listed.
pub fn choose_setting<T: Copy>(validated: &[(T, Evaluated)]) -> T {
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

/// The candidate a row tuned in closed loop is evaluated at, of `validated` (each candidate,
/// slowest rates first, with its validation rollouts at its own chosen execution): of those
/// whose validation successes are within `tolerance` (a share of the rollouts) of the most
/// successful one's, the fastest (shortest mean completion time); with nothing succeeding,
/// the first listed. Its index.
pub fn choose_fastest_within(validated: &[Evaluated], tolerance: f64) -> usize {
    let best = validated.iter().map(|e| e.successes).max().unwrap_or(0);
    if best == 0 {
        return 0;
    }
    let mean_time = |e: &Evaluated| mean_se(&e.times_s).0;
    let near_best = |e: &Evaluated| (best - e.successes) as f64 <= tolerance * e.rollouts.max(1) as f64 + 1e-9;
    let mut chosen: Option<usize> = None;
    for (k, e) in validated.iter().enumerate() {
        if e.successes > 0 && near_best(e) && chosen.is_none_or(|c| mean_time(e) < mean_time(&validated[c])) {
            chosen = Some(k);
        }
    }
    chosen.unwrap_or(0)
}
