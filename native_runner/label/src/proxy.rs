//! DemoSpeedup's proxy policy: a Normal Speed policy (ONNX, from `volt export`) sampled along
//! each demo, with the object layouts of a simulated dataset when the policy observes them.

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

use volt_core::episode::Episode;
use volt_core::sim::tasks::Layout;
use volt_policy::onnx_runtime::{default_threads, find_library, OnnxPolicy};

use crate::LabelError;

/// Where the proxy policy is and how it is sampled.
#[derive(Clone, Debug)]
pub struct ProxySettings {
    /// The policy (`volt export`'s ONNX file).
    pub policy: PathBuf,
    /// libonnxruntime.so (default: $ORT_DYLIB_PATH, else .tools/onnxruntime/).
    pub onnxruntime: Option<PathBuf>,
    /// Samples drawn per query (at least 2 are drawn).
    pub samples_per_step: usize,
    /// Query the policy every this many steps (the steps between take the chunk's later actions).
    pub query_every_steps: usize,
}

/// The proxy policy of a DemoSpeedup run and the scenes of a simulated dataset.
pub(crate) struct Proxy {
    policy: OnnxPolicy,
    pub(crate) path: PathBuf,
    layouts: BTreeMap<String, Layout>,
    dataset: PathBuf,
    samples: usize,
    every: usize,
}

impl Proxy {
    pub(crate) fn open(settings: &ProxySettings, dataset: &Path) -> Result<Self, LabelError> {
        let library = find_library(settings.onnxruntime.as_deref())?;
        let policy = OnnxPolicy::open(&settings.policy, &library, default_threads())?;
        let sim = dataset.join(volt_datasets::sim_dir::SIM_FILE);
        let layouts = if sim.is_file() { volt_datasets::sim_dir::read_layouts(dataset)? } else { Default::default() };
        if !policy.spec.obs.objects.is_empty() && layouts.is_empty() {
            return Err(LabelError::file(
                &settings.policy,
                "observes simulated object poses but the dataset has no sim.json",
            ));
        }
        Ok(Proxy {
            policy,
            path: settings.policy.clone(),
            layouts,
            dataset: dataset.to_path_buf(),
            samples: settings.samples_per_step.max(2),
            every: settings.query_every_steps,
        })
    }

    /// Samples [T, S, A] along `episode`: their shape and values.
    pub(crate) fn samples(&mut self, episode: &Episode) -> Result<(Vec<usize>, Vec<f64>), LabelError> {
        let spec = self.policy.spec.clone();
        let extra = match self.layouts.get(&episode.id) {
            Some(layout) if !spec.obs.objects.is_empty() => {
                volt_policy::data::object_features(layout, &spec.obs.objects)
                    .map_err(|e| LabelError::file(&self.path, e))?
            }
            None if !spec.obs.objects.is_empty() => {
                return Err(LabelError::file(
                    &self.dataset,
                    format!("sim.json has no layout for episode {}", episode.id),
                ))
            }
            _ => Vec::new(),
        };
        let data =
            volt_policy::proxy::proxy_samples(&mut self.policy, &spec, episode, &extra, self.samples, self.every, 0)
                .map_err(|e| LabelError::file(&self.path, e))?;
        Ok((vec![episode.frame_count(), self.samples, spec.model.action_dim], data))
    }
}
