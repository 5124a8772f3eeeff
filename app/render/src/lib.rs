//! The simulated tabletop drawn with wgpu: [`scene`] renders the primitives of
//! `volt_core::sim::view` into any colour target (the editor's physics view, in the browser
//! and the desktop window); [`offscreen`] (native only) renders the simulated cameras into
//! images for recorded demos and camera policies.

#[cfg(not(target_arch = "wasm32"))]
pub mod offscreen;
pub mod scene;

/// Why a camera frame could not be rendered.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
pub enum RenderError {
    #[error(
        "no graphics adapter for the cameras ({0}); on a machine without a GPU install Mesa's software Vulkan driver (apt-get install mesa-vulkan-drivers), or record without cameras (--no-cameras)"
    )]
    NoAdapter(String),
    #[error("camera size {width}×{height}: give 1–4096 pixels each way")]
    Size { width: u32, height: u32 },
    #[error("rendering the cameras failed: {0}")]
    Failed(String),
    #[error("cannot encode a camera frame: {0}")]
    Encode(String),
}
