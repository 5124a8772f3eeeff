//! `volt export`: a finished run's EMA model written as an ONNX file, optionally run in ONNX
//! Runtime and compared with the burn model over a whole chunk.

use std::io::Write;
use std::path::PathBuf;

use burn::prelude::*;
use volt_files::output::write_atomic;

use crate::check::compare_with_onnx;
use crate::train::{load_model, read_spec, FINAL_MODEL};
use crate::{onnx, onnx_runtime, PolicyError};

/// The largest difference between ONNX Runtime's and burn's chunk that passes the check.
pub const CHECK_TOLERANCE: f32 = 1e-4;

/// An export as asked for.
#[derive(Clone, Debug)]
pub struct ExportSpec {
    /// A run directory written by `volt train`.
    pub run_dir: PathBuf,
    /// The ONNX file to write.
    pub onnx: PathBuf,
    /// Also compare the file in ONNX Runtime with the burn model.
    pub check: bool,
    /// libonnxruntime.so (None: the default places).
    pub onnxruntime: Option<PathBuf>,
}

/// Writes the ONNX file and its summary line to `out` and, when asked, checks it (one more
/// line); whether the check passed (true when none was asked for).
pub fn run(spec: &ExportSpec, out: &mut dyn Write) -> Result<bool, PolicyError> {
    let policy = read_spec(&spec.run_dir)?;
    let weights = spec.run_dir.join(FINAL_MODEL);
    if !weights.is_file() {
        return Err(PolicyError::file(
            &spec.run_dir,
            format!("has no {FINAL_MODEL}: the run has not finished; resume it with `volt train … --resume`"),
        ));
    }
    let model = load_model(&policy, &weights, &Device::default())?;
    let bytes = onnx::export(&model, &policy);
    write_atomic(&spec.onnx, &bytes)?;
    writeln!(
        out,
        "{}: {} bytes, opset {}, inputs {}",
        spec.onnx.display(),
        bytes.len(),
        onnx::OPSET,
        onnx::input_names(&policy).join(", ")
    )
    .ok();
    if !spec.check {
        return Ok(true);
    }
    let library = onnx_runtime::find_library(spec.onnxruntime.as_deref())?;
    let mut onnx_policy = onnx_runtime::OnnxPolicy::open(&spec.onnx, &library, 1)?;
    let worst = compare_with_onnx(&policy, &model, &mut onnx_policy).map_err(|e| PolicyError::file(&spec.onnx, e))?;
    let ok = worst <= CHECK_TOLERANCE;
    writeln!(
        out,
        "check: ONNX Runtime vs burn over {} DDIM steps of a chunk (with and without EAG): max |Δ| = {worst:.2e} ({})",
        policy.preset.train.inference_steps,
        if ok { "within 1e-4" } else { "OVER 1e-4" }
    )
    .ok();
    Ok(ok)
}
