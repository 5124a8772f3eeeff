//! The DemoSpeedup labeller (Guo et al. 2025), as its public code does it: a proxy policy
//! trained on the normal-speed demos is sampled along each demo; the spread of its samples
//! at a step (a Gaussian-kernel entropy estimate) says how precise the step is. HDBSCAN on
//! `[zscore(t), zscore(H)]` groups steps; a cluster is precise if any member's entropy is
//! below the episode's mean; noise is casual; the first steps are always casual.
//!
//! The samples come from the caller (shape `[T, S, A]`: steps, samples per step, action
//! dimensions), in the policy's normalised action space (the kernel bandwidth is 1 there).
//! DemoSpeedup's own resampling, [`keep_frames`], is here too: precise steps advance by 2,
//! casual ones by 4 only when the next 4 steps are all casual, else to the next precise step.

use std::collections::BTreeMap;

use serde_json::json;

use super::clustering::{hdbscan, ClusterError};
use super::{segments_from_flags, StretchTexts};
use crate::labels::schema::{check_timebase, LabelError, Labels, Provenance};

/// DemoSpeedup's knobs, with its defaults.
#[derive(Clone, Debug, PartialEq)]
pub struct DemoSpeedupParams {
    /// Kernel bandwidth h in normalised action space.
    pub bandwidth: f64,
    pub min_cluster_size: usize,
    /// The first steps are always casual.
    pub casual_prefix_steps: usize,
}

impl Default for DemoSpeedupParams {
    fn default() -> Self {
        DemoSpeedupParams { bandwidth: 1.0, min_cluster_size: 5, casual_prefix_steps: 50 }
    }
}

/// Why an episode cannot be labelled.
#[derive(Clone, Debug, PartialEq, thiserror::Error)]
pub enum DemoSpeedupError {
    #[error("samples: {0}")]
    Samples(String),
    #[error("HDBSCAN: {0}")]
    Cluster(#[from] ClusterError),
    #[error("labels: {0}")]
    Labels(#[from] LabelError),
}

/// Action samples of one episode: `steps × samples × dims`, row-major.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Samples<'a> {
    pub steps: usize,
    pub samples: usize,
    pub dims: usize,
    pub data: &'a [f64],
}

impl Samples<'_> {
    fn check(&self) -> Result<(), DemoSpeedupError> {
        if self.steps == 0 || self.samples < 2 || self.dims == 0 {
            return Err(DemoSpeedupError::Samples(format!(
                "shape [{}, {}, {}]: needs at least 1 step, 2 samples per step and 1 dimension",
                self.steps, self.samples, self.dims
            )));
        }
        if self.data.len() != self.steps * self.samples * self.dims {
            return Err(DemoSpeedupError::Samples(format!(
                "{} values do not make shape [{}, {}, {}]",
                self.data.len(),
                self.steps,
                self.samples,
                self.dims
            )));
        }
        if let Some(i) = self.data.iter().position(|v| !v.is_finite()) {
            let (step, rest) = (i / (self.samples * self.dims), i % (self.samples * self.dims));
            return Err(DemoSpeedupError::Samples(format!(
                "step {step}, sample {}, dimension {}: {} is not a finite number",
                rest / self.dims,
                rest % self.dims,
                self.data[i]
            )));
        }
        Ok(())
    }

    fn step(&self, t: usize) -> Vec<&[f64]> {
        let block = &self.data[t * self.samples * self.dims..(t + 1) * self.samples * self.dims];
        block.chunks(self.dims).collect()
    }
}

/// The entropy estimate of one step's samples:
/// `density_i = mean_j exp(−|x_i − x_j|² / 2h²)`, `H = −mean_i ln(density_i + 1e-8)`.
pub fn step_entropy(samples: &[&[f64]], bandwidth: f64) -> f64 {
    let n = samples.len() as f64;
    let scale = 2.0 * bandwidth * bandwidth;
    let log_densities: f64 = samples
        .iter()
        .map(|xi| {
            let density = samples
                .iter()
                .map(|xj| (-xi.iter().zip(*xj).map(|(a, b)| (a - b) * (a - b)).sum::<f64>() / scale).exp())
                .sum::<f64>()
                / n;
            (density + 1e-8).ln()
        })
        .sum();
    -log_densities / n
}

fn zscore(values: &[f64]) -> Vec<f64> {
    let n = values.len() as f64;
    let mean = values.iter().sum::<f64>() / n;
    let std = (values.iter().map(|v| (v - mean) * (v - mean)).sum::<f64>() / n).sqrt();
    values.iter().map(|v| if std > 0.0 { (v - mean) / std } else { 0.0 }).collect()
}

/// Which steps are precise, from their entropies, with the HDBSCAN labels behind it.
pub fn precise_steps(entropy: &[f64], params: &DemoSpeedupParams) -> Result<(Vec<bool>, Vec<i64>), DemoSpeedupError> {
    let t: Vec<f64> = (0..entropy.len()).map(|i| i as f64).collect();
    let features: Vec<Vec<f64>> = zscore(&t).into_iter().zip(zscore(entropy)).map(|(a, b)| vec![a, b]).collect();
    let clusters = hdbscan(&features, params.min_cluster_size, None)?;
    let mean = entropy.iter().sum::<f64>() / entropy.len() as f64;
    let mut precise_cluster: BTreeMap<i64, bool> = BTreeMap::new();
    for (&cluster, &h) in clusters.iter().zip(entropy) {
        if cluster != -1 {
            *precise_cluster.entry(cluster).or_default() |= h < mean;
        }
    }
    let precise = clusters
        .iter()
        .enumerate()
        .map(|(i, c)| i >= params.casual_prefix_steps && *c != -1 && precise_cluster[c])
        .collect();
    Ok((precise, clusters))
}

/// What the labeller found, for inspection beside the labels.
#[derive(Clone, Debug, PartialEq)]
pub struct DemoSpeedupResult {
    pub labels: Labels,
    pub entropy: Vec<f64>,
    pub clusters: Vec<i64>,
}

/// Labels one episode from its proxy-policy samples (one step per frame).
pub fn demospeedup_labels(
    episode_id: &str,
    fps: f64,
    samples: &Samples<'_>,
    params: &DemoSpeedupParams,
    created_at: &str,
) -> Result<DemoSpeedupResult, DemoSpeedupError> {
    samples.check()?;
    check_timebase(fps, samples.steps as u64)?;
    if !(params.bandwidth.is_finite() && params.bandwidth > 0.0) {
        return Err(DemoSpeedupError::Samples(format!("bandwidth {} must be positive", params.bandwidth)));
    }
    let entropy: Vec<f64> = (0..samples.steps).map(|t| step_entropy(&samples.step(t), params.bandwidth)).collect();
    let (precise, clusters) = precise_steps(&entropy, params)?;
    let texts = StretchTexts {
        precise: ("low-entropy steps", "the proxy policy's samples agree here (a low-entropy cluster): precise"),
        casual: ("high-entropy steps", "the proxy policy's samples spread here, or no low-entropy cluster: casual"),
    };
    let segments = segments_from_flags(&precise, fps, &texts)?;
    let mut provenance = Provenance::new("demospeedup", env!("CARGO_PKG_VERSION"), created_at);
    provenance.parameters = BTreeMap::from([
        ("bandwidth".to_string(), json!(params.bandwidth)),
        ("min_cluster_size".to_string(), json!(params.min_cluster_size)),
        ("casual_prefix_steps".to_string(), json!(params.casual_prefix_steps)),
        ("samples_per_step".to_string(), json!(samples.samples)),
    ]);
    Ok(DemoSpeedupResult {
        labels: Labels {
            episode_id: episode_id.to_string(),
            fps,
            frame_count: samples.steps as u64,
            segments,
            provenance,
        },
        entropy,
        clusters,
    })
}

/// DemoSpeedup's own resampling of a demo: the frames it keeps.
pub fn keep_frames(precise: &[bool]) -> Vec<usize> {
    let mut kept = Vec::new();
    let mut i = 0;
    while i < precise.len() {
        kept.push(i);
        i = if precise[i] {
            i + 2
        } else if (i + 1..=i + 4).all(|j| j < precise.len() && !precise[j]) {
            i + 4
        } else {
            (i + 1..precise.len()).find(|&j| precise[j]).unwrap_or(precise.len())
        };
    }
    kept
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::labels::schema::SegmentKind;
    use wasm_bindgen_test::wasm_bindgen_test;

    #[wasm_bindgen_test(unsupported = test)]
    fn entropy_by_hand() {
        // Two samples 1 apart, h = 1: each density is (1 + e^−½)/2.
        let expected = -((1.0 + (-0.5f64).exp()) / 2.0 + 1e-8).ln();
        assert!((step_entropy(&[&[0.0], &[1.0]], 1.0) - expected).abs() < 1e-12);
        // Identical samples: density 1, entropy −ln(1 + 1e-8) ≈ 0.
        assert!(step_entropy(&[&[0.3, 0.1], &[0.3, 0.1], &[0.3, 0.1]], 1.0).abs() < 1e-7);
    }

    #[wasm_bindgen_test(unsupported = test)]
    fn keep_frames_follows_the_stepping_rule() {
        let p = |text: &str| text.chars().map(|c| c == 'P').collect::<Vec<_>>();
        // casual ×4 while the next 4 are casual; else jump to the next precise; precise ×2.
        assert_eq!(keep_frames(&p("cccccccccPPPPPcc")), vec![0, 4, 8, 9, 11, 13, 15]);
        assert_eq!(keep_frames(&p("cccc")), vec![0]);
        assert_eq!(keep_frames(&p("PPPP")), vec![0, 2]);
    }

    #[wasm_bindgen_test(unsupported = test)]
    fn agreeing_samples_make_maintain_speed() {
        // 120 steps of 2-D samples: wide spread, except steps 70–89 where they agree.
        let (steps, per_step) = (120, 10);
        let mut data = Vec::new();
        for t in 0..steps {
            for s in 0..per_step {
                let spread = if (70..90).contains(&t) { 0.05 } else { 1.5 };
                let phase = (t * 31 + s * 17) as f64;
                data.extend([spread * phase.sin(), spread * (1.3 * phase).cos()]);
            }
        }
        let samples = Samples { steps, samples: per_step, dims: 2, data: &data };
        let result = demospeedup_labels("e", 20.0, &samples, &DemoSpeedupParams::default(), "now").unwrap();
        let kinds = result.labels.kind_per_frame();
        assert_eq!(kinds[80], SegmentKind::MaintainSpeed, "{:?}", result.labels.segments);
        assert!(kinds[..50].iter().all(|k| *k == SegmentKind::SpeedUp));
        assert_eq!(kinds[110], SegmentKind::SpeedUp);
        let bad = Samples { steps, samples: per_step, dims: 2, data: &data[..10] };
        assert!(demospeedup_labels("e", 20.0, &bad, &DemoSpeedupParams::default(), "now").is_err());
    }
}
