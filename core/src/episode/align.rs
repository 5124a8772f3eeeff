//! Aligning recorded streams onto the nominal control-rate grid.
//!
//! Recordings stamp every stream on its own clock: joint states at 20 Hz or 1 kHz with jitter,
//! cameras a few milliseconds late. An episode needs one row per control step, so each stream
//! is sampled on a common grid: numeric streams are interpolated between the bracketing
//! samples, images take the nearest sample. Both report how far the grid is from the nearest
//! real sample, so a user can see whether the chosen rate fits the recording.
//!
//! Times are integer nanoseconds (as MCAP stores them) to keep long recordings exact.

use serde::Serialize;

/// Why a stream cannot be aligned.
#[derive(Clone, Debug, PartialEq, Eq, thiserror::Error)]
pub enum AlignError {
    #[error("time goes backwards at message {index}: its stamp {} s comes after {} s", seconds(*later_ns), seconds(*earlier_ns))]
    Backwards { index: usize, earlier_ns: u64, later_ns: u64 },
    #[error("no samples")]
    Empty,
    #[error("the rate must be a positive number of hertz, not {0}")]
    BadRate(String),
}

fn seconds(ns: u64) -> String {
    format!("{}.{:09}", ns / 1_000_000_000, ns % 1_000_000_000)
}

/// Checks that sample times never decrease.
pub fn check_monotonic(times_ns: &[u64]) -> Result<(), AlignError> {
    if times_ns.is_empty() {
        return Err(AlignError::Empty);
    }
    match times_ns.windows(2).position(|w| w[1] < w[0]) {
        Some(i) => Err(AlignError::Backwards { index: i + 1, earlier_ns: times_ns[i], later_ns: times_ns[i + 1] }),
        None => Ok(()),
    }
}

/// The grid `start, start + 1/rate, …` up to and including `end` (within half a nanosecond).
pub fn grid_ns(start_ns: u64, end_ns: u64, rate_hz: f64) -> Result<Vec<u64>, AlignError> {
    if !(rate_hz.is_finite() && rate_hz > 0.0) {
        return Err(AlignError::BadRate(rate_hz.to_string()));
    }
    let period_ns = 1e9 / rate_hz;
    let span = end_ns.saturating_sub(start_ns) as f64;
    let steps = (span / period_ns + 1e-6).floor() as u64;
    Ok((0..=steps).map(|k| start_ns + (k as f64 * period_ns).round() as u64).collect())
}

/// How far the grid points are from the samples they were made from.
#[derive(Clone, Copy, Debug, Default, PartialEq, Serialize)]
pub struct AlignmentError {
    pub mean_ms: f64,
    pub max_ms: f64,
}

impl AlignmentError {
    fn of(distances_ns: impl Iterator<Item = u64>) -> Self {
        let (mut sum, mut max, mut count) = (0.0, 0.0f64, 0usize);
        for d in distances_ns {
            let ms = d as f64 / 1e6;
            sum += ms;
            max = max.max(ms);
            count += 1;
        }
        AlignmentError { mean_ms: if count == 0 { 0.0 } else { sum / count as f64 }, max_ms: max }
    }
}

/// For each grid time, the index of the nearest sample (ties to the earlier one).
/// `times_ns` must be sorted (see [`check_monotonic`]).
pub fn nearest(times_ns: &[u64], grid: &[u64]) -> (Vec<usize>, AlignmentError) {
    let mut indices = Vec::with_capacity(grid.len());
    let mut i = 0;
    for &t in grid {
        while i + 1 < times_ns.len() && times_ns[i + 1] <= t {
            i += 1;
        }
        let pick = if i + 1 < times_ns.len() && times_ns[i + 1] - t < t.abs_diff(times_ns[i]) { i + 1 } else { i };
        indices.push(pick);
    }
    let error = AlignmentError::of(indices.iter().zip(grid).map(|(&k, &t)| times_ns[k].abs_diff(t)));
    (indices, error)
}

/// The bracketing samples and interpolation weight of one grid time.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Bracket {
    pub lower: usize,
    pub upper: usize,
    /// Weight of `upper` (0 at `lower`, 1 at `upper`).
    pub weight: f64,
}

/// For each grid time, the samples on either side and the weight between them (clamped at
/// the ends). The error is the distance to the nearest of the two.
pub fn brackets(times_ns: &[u64], grid: &[u64]) -> (Vec<Bracket>, AlignmentError) {
    let mut out = Vec::with_capacity(grid.len());
    let mut i = 0;
    for &t in grid {
        while i + 1 < times_ns.len() && times_ns[i + 1] <= t {
            i += 1;
        }
        let bracket = if t <= times_ns[i] || i + 1 == times_ns.len() {
            Bracket { lower: i, upper: i, weight: 0.0 }
        } else {
            let span = (times_ns[i + 1] - times_ns[i]) as f64;
            Bracket { lower: i, upper: i + 1, weight: (t - times_ns[i]) as f64 / span }
        };
        out.push(bracket);
    }
    let error = AlignmentError::of(
        out.iter().zip(grid).map(|(b, &t)| times_ns[b.lower].abs_diff(t).min(times_ns[b.upper].abs_diff(t))),
    );
    (out, error)
}

/// Interpolates row-major `rows` (one row of `width` values per sample) at the brackets.
pub fn interpolate(rows: &[f64], width: usize, brackets: &[Bracket]) -> Vec<f64> {
    let row = |k: usize| &rows[k * width..(k + 1) * width];
    brackets
        .iter()
        .flat_map(|b| {
            row(b.lower)
                .iter()
                .zip(row(b.upper))
                .map(move |(a, c)| if b.weight == 0.0 { *a } else { a + (c - a) * b.weight })
        })
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;
    use wasm_bindgen_test::wasm_bindgen_test;

    const MS: u64 = 1_000_000;

    #[wasm_bindgen_test(unsupported = test)]
    fn grid_covers_the_span_at_the_rate() {
        assert_eq!(grid_ns(0, 100 * MS, 20.0).unwrap(), vec![0, 50 * MS, 100 * MS]);
        assert_eq!(grid_ns(10, 10 + 99 * MS, 20.0).unwrap(), vec![10, 10 + 50 * MS]);
        assert_eq!(grid_ns(5, 5, 20.0).unwrap(), vec![5]);
        assert!(grid_ns(0, 1, 0.0).is_err());
        assert_eq!(grid_ns(0, 3 * 1_000_000_000, 30.0).unwrap().len(), 91);
    }

    #[wasm_bindgen_test(unsupported = test)]
    fn nearest_samples_and_their_error() {
        let times = [0, 52 * MS, 98 * MS, 160 * MS];
        let grid = grid_ns(0, 150 * MS, 20.0).unwrap();
        let (picked, error) = nearest(&times, &grid);
        assert_eq!(picked, vec![0, 1, 2, 3]);
        assert_eq!(error.max_ms, 10.0);
        assert_eq!(error.mean_ms, (0.0 + 2.0 + 2.0 + 10.0) / 4.0);
        // A tie goes to the earlier sample.
        assert_eq!(nearest(&[0, 10], &[5]).0, vec![0]);
    }

    #[wasm_bindgen_test(unsupported = test)]
    fn interpolation_between_brackets_and_clamping_at_the_ends() {
        let times = [10 * MS, 20 * MS, 40 * MS];
        let rows = [0.0, 100.0, 1.0, 110.0, 3.0, 130.0];
        let (b, error) = brackets(&times, &[0, 10 * MS, 15 * MS, 30 * MS, 50 * MS]);
        assert_eq!(interpolate(&rows, 2, &b), vec![0.0, 100.0, 0.0, 100.0, 0.5, 105.0, 2.0, 120.0, 3.0, 130.0]);
        assert_eq!(error.max_ms, 10.0);
        // Exactly on a sample the value is copied, bit for bit.
        let exact = [0.1 + 0.2];
        let (b, _) = brackets(&[0, 5], &[0]);
        assert_eq!(interpolate(&exact, 1, &b[..1]), vec![0.1 + 0.2]);
    }

    #[wasm_bindgen_test(unsupported = test)]
    fn backwards_time_is_found() {
        assert!(check_monotonic(&[1, 2, 2, 3]).is_ok());
        assert_eq!(
            check_monotonic(&[1, 5, 4]).unwrap_err(),
            AlignError::Backwards { index: 2, earlier_ns: 5, later_ns: 4 }
        );
        assert_eq!(check_monotonic(&[]).unwrap_err(), AlignError::Empty);
    }
}
