//! An exported policy run by ONNX Runtime (ort, loading libonnxruntime at run time): the
//! library is found, the file opened and checked (its embedded spec, its inputs' names and
//! shapes), and the session wrapped as a [`NoisePredictor`].

use std::path::{Path, PathBuf};
use std::sync::OnceLock;

use ort::session::Session;
use ort::value::Tensor;

use super::onnx::{input_names, OUTPUT};
use super::sampler::{NetInput, NoisePredictor, Stacked};
use super::PolicySpec;
use crate::PolicyError;

/// The ONNX Runtime release install-prereqs.sh fetches.
pub const ORT_VERSION: &str = "1.32.0";

/// Where libonnxruntime is: `explicit`, else $ORT_DYLIB_PATH, else `.tools/onnxruntime/` of the
/// current directory or of a directory above the `volt` executable (a checkout's build).
pub fn find_library(explicit: Option<&Path>) -> Result<PathBuf, PolicyError> {
    if let Some(path) = explicit {
        return if path.is_file() {
            Ok(path.to_path_buf())
        } else {
            Err(PolicyError::file(path, "is not a file: give the path of libonnxruntime.so"))
        };
    }
    if let Some(path) = std::env::var_os("ORT_DYLIB_PATH") {
        let path = PathBuf::from(path);
        return if path.is_file() {
            Ok(path)
        } else {
            Err(PolicyError::file(&path, "(from ORT_DYLIB_PATH) is not a file"))
        };
    }
    let relative = PathBuf::from(".tools/onnxruntime").join(format!("libonnxruntime.so.{ORT_VERSION}"));
    let mut places = vec![std::env::current_dir().unwrap_or_default()];
    if let Ok(exe) = std::env::current_exe() {
        places.extend(exe.ancestors().skip(1).map(Path::to_path_buf));
    }
    places.iter().map(|p| p.join(&relative)).find(|p| p.is_file()).ok_or_else(|| {
        PolicyError::invalid(format!(
            "ONNX Runtime {ORT_VERSION} was not found: run `bash scripts/install-prereqs.sh`, set ORT_DYLIB_PATH or give --onnxruntime PATH"
        ))
    })
}

/// The process's ONNX Runtime environment (one per process; the first library found wins).
pub fn environment(library: &Path) -> Result<&'static ort::environment::Environment, PolicyError> {
    static ENVIRONMENT: OnceLock<Result<ort::environment::Environment, String>> = OnceLock::new();
    let result = ENVIRONMENT.get_or_init(|| {
        let builder = ort::init_from(library).map_err(|e| format!("loading {}: {e}", library.display()))?;
        builder.with_name("volt").build().map_err(|e| format!("starting ONNX Runtime: {e}"))
    });
    result.as_ref().map_err(|e| PolicyError::file(library, e))
}

/// ONNX Runtime's intra-op threads where none are asked for: every core.
pub fn default_threads() -> usize {
    std::thread::available_parallelism().map_or(1, |n| n.get())
}

/// An exported policy in an ONNX Runtime session.
pub struct OnnxPolicy {
    pub spec: PolicySpec,
    session: Session,
}

impl OnnxPolicy {
    /// Opens `path`, reads its spec and checks its inputs against it.
    pub fn open(path: &Path, library: &Path, threads: usize) -> Result<Self, PolicyError> {
        let env = environment(library)?;
        let bytes = std::fs::read(path).map_err(|e| PolicyError::file(path, e))?;
        let session = Session::builder(env)
            .and_then(|b| b.with_intra_threads(threads.max(1)).map_err(Into::into))
            .and_then(|mut b| b.commit_from_memory(&bytes))
            .map_err(|e| PolicyError::file(path, format!("is not a policy ONNX Runtime can load: {e}")))?;
        let spec_json = session.metadata().ok().and_then(|m| m.custom(PolicySpec::ONNX_KEY)).ok_or_else(|| {
            PolicyError::file(
                path,
                format!("has no \"{}\" metadata: export it with `volt export RUN --onnx FILE`", PolicySpec::ONNX_KEY),
            )
        })?;
        let spec: PolicySpec = serde_json::from_str(&spec_json)
            .map_err(|e| e.to_string())
            .and_then(|spec: PolicySpec| spec.check().map(|()| spec))
            .map_err(|e| {
                PolicyError::file(
                    path,
                    format!(
                        "metadata \"{}\": {e}; export the run again with this version's `volt export RUN --onnx FILE`",
                        PolicySpec::ONNX_KEY
                    ),
                )
            })?;
        let wanted = input_names(&spec);
        let found: Vec<&str> = session.inputs().iter().map(|o| o.name()).collect();
        if found != wanted {
            return Err(PolicyError::file(
                path,
                format!("has inputs [{}] where a policy has [{}]", found.join(", "), wanted.join(", ")),
            ));
        }
        let outputs: Vec<&str> = session.outputs().iter().map(|o| o.name()).collect();
        if outputs != [OUTPUT] {
            return Err(PolicyError::file(
                path,
                format!("has outputs [{}] where a policy has one, \"{OUTPUT}\"", outputs.join(", ")),
            ));
        }
        let m = &spec.model;
        for (outlet, dims) in session.inputs().iter().zip(expected_dims(&spec)) {
            let shape: Vec<i64> =
                outlet.dtype().tensor_shape().map(|s| s.iter().copied().collect()).unwrap_or_default();
            // The batch is dynamic (−1); every other dimension must be the spec's.
            let ok = shape.len() == dims.len() && shape.iter().zip(&dims).skip(1).all(|(a, b)| *a == *b as i64);
            if !ok {
                return Err(PolicyError::file(
                    path,
                    format!(
                        "input \"{}\" has shape {:?} where the policy's spec (obs {} × {}, actions {} × {}) needs [batch, {:?}]",
                        outlet.name(),
                        shape,
                        m.obs_horizon,
                        m.obs_dim,
                        m.pred_horizon,
                        m.action_dim,
                        &dims[1..]
                    ),
                ));
            }
        }
        Ok(OnnxPolicy { spec, session })
    }
}

/// The shape of each input, batch first (its value here is unused).
fn expected_dims(spec: &PolicySpec) -> Vec<Vec<usize>> {
    let m = &spec.model;
    let mut dims = vec![vec![1, m.pred_horizon, m.action_dim], vec![1], vec![1, m.obs_horizon, m.obs_dim]];
    if let Some(image) = &m.image {
        dims.push(vec![1, m.obs_horizon, image.cameras.len(), 3, image.height_px, image.width_px]);
    }
    dims.push(vec![1, m.future_horizon, m.action_dim]);
    dims.push(vec![1]);
    dims
}

impl NoisePredictor for OnnxPolicy {
    fn predict(&mut self, inputs: &[NetInput]) -> Result<Vec<Vec<f32>>, String> {
        let x = Stacked::of(inputs, self.spec.model.image.is_some())?;
        let mut values = vec![x.sample.clone(), x.timestep.clone(), x.obs.clone()];
        values.extend(x.images.clone());
        values.push(x.future.clone());
        values.push(x.future_on.clone());
        let mut feed = Vec::with_capacity(values.len());
        for ((name, value), mut shape) in input_names(&self.spec).into_iter().zip(values).zip(expected_dims(&self.spec))
        {
            shape[0] = x.batch;
            let shape: Vec<i64> = shape.iter().map(|d| *d as i64).collect();
            let tensor = Tensor::from_array((shape, value)).map_err(|e| format!("input {name}: {e}"))?;
            feed.push((name, tensor));
        }
        let outputs = self.session.run(feed).map_err(|e| format!("ONNX Runtime: {e}"))?;
        let (_, epsilon) = outputs
            .get(OUTPUT)
            .ok_or_else(|| format!("ONNX Runtime gave no output \"{OUTPUT}\""))?
            .try_extract_tensor::<f32>()
            .map_err(|e| format!("output {OUTPUT}: {e}"))?;
        Ok(x.split(epsilon))
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::model::Denoiser;
    use crate::onnx::export;
    use crate::test_support::spec;
    use burn::prelude::Device;

    fn library() -> PathBuf {
        find_library(None).expect("install-prereqs.sh fetched libonnxruntime")
    }

    #[test]
    fn an_untrained_export_runs_in_onnx_runtime_as_in_burn() {
        let spec = spec();
        let model = Denoiser::new(&spec.model, &Device::default()).unwrap();
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("p.onnx");
        std::fs::write(&path, export(&model, &spec)).unwrap();
        let mut policy = OnnxPolicy::open(&path, &library(), 1).unwrap();
        assert_eq!(policy.spec, spec);
        let worst = crate::check::compare_with_onnx(&spec, &model, &mut policy).unwrap();
        assert!(worst < 1e-5, "max |Δ| {worst}");
    }

    /// The error of opening an export of `spec`'s model whose metadata claims `claimed`.
    fn opened_with_metadata(claimed: &PolicySpec) -> String {
        let spec = spec();
        let model = Denoiser::new(&spec.model, &Device::default()).unwrap();
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("mismatch.onnx");
        let mut bytes = export(&model, &spec);
        // One digit for another keeps the metadata's length, so the protobuf stays valid.
        let (honest, lying) = (serde_json::to_string(&spec).unwrap(), serde_json::to_string(claimed).unwrap());
        assert_eq!(honest.len(), lying.len());
        let at = bytes.windows(honest.len()).position(|w| w == honest.as_bytes()).unwrap();
        bytes[at..at + honest.len()].copy_from_slice(lying.as_bytes());
        std::fs::write(&path, &bytes).unwrap();
        let error = OnnxPolicy::open(&path, &library(), 1).err().expect("refused").to_string();
        assert!(error.contains("mismatch.onnx"), "{error}");
        error
    }

    #[test]
    fn a_file_whose_graph_does_not_match_its_spec_is_refused_with_the_shapes() {
        let mut claimed = spec();
        claimed.model.pred_horizon = 9;
        let error = opened_with_metadata(&claimed);
        assert!(error.contains("input \"sample\" has shape [-1, 8, 8]"), "{error}");
    }

    #[test]
    fn a_file_whose_spec_disagrees_with_itself_is_refused_by_field() {
        let mut claimed = spec();
        claimed.model.obs_dim = 9;
        let error = opened_with_metadata(&claimed);
        assert!(error.contains("(obs) has 8 values where model.obs_dim is 9; export the run again"), "{error}");
    }
}
