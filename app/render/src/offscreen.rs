//! Offscreen rendering of the simulated cameras with the scene renderer: a wgpu device
//! on whatever adapter the machine has (without a GPU, Mesa's lavapipe software Vulkan driver,
//! which `scripts/install-prereqs.sh` installs), one colour and depth target of the camera's
//! size, and the frame read back as RGB.

use nalgebra::Isometry3;
use volt_core::robot::{hand_pose, JOINTS};
use volt_core::sim::tasks::Layout;
use volt_core::sim::view::{arm_primitives, table_primitives, view_projection, CameraSpec, Primitive};

use crate::scene::{matrix_f32, SceneRenderer, DEPTH_FORMAT};
use crate::RenderError;

/// JPEG quality of the rendered camera frames (the demos' recordings, the policy's cameras).
pub const CAMERA_JPEG_QUALITY: u8 = 85;

const COLOR_FORMAT: wgpu::TextureFormat = wgpu::TextureFormat::Rgba8UnormSrgb;
/// The background: a pale grey-blue wall (linear RGB).
const BACKGROUND: wgpu::Color = wgpu::Color { r: 0.55, g: 0.6, b: 0.68, a: 1.0 };

/// A device and targets for frames of one size.
pub struct Offscreen {
    device: wgpu::Device,
    queue: wgpu::Queue,
    renderer: SceneRenderer,
    color: wgpu::Texture,
    depth: wgpu::Texture,
    readback: wgpu::Buffer,
    width: u32,
    height: u32,
    padded_row_bytes: u32,
    /// The adapter's name and backend, e.g. "llvmpipe (LLVM 15.0.6, 256 bits) (Vulkan)".
    pub adapter: String,
}

fn no_adapter(reason: impl std::fmt::Display) -> RenderError {
    RenderError::NoAdapter(reason.to_string())
}

fn failed(reason: impl std::fmt::Display) -> RenderError {
    RenderError::Failed(reason.to_string())
}

impl Offscreen {
    pub fn new(width: u32, height: u32) -> Result<Self, RenderError> {
        if width == 0 || height == 0 || width > 4096 || height > 4096 {
            return Err(RenderError::Size { width, height });
        }
        // Mesa's device-select layer looks for a display server to pick a GPU and prints an
        // error when there is none; offscreen rendering needs no display, so skip the layer.
        // (Called before any other thread of the process reads the environment.)
        if std::env::var_os("NODEVICE_SELECT").is_none() {
            std::env::set_var("NODEVICE_SELECT", "1");
        }
        // Vulkan first (GPUs, and lavapipe without one), OpenGL only where there is no Vulkan.
        let request = |backends| {
            let mut descriptor = wgpu::InstanceDescriptor::new_without_display_handle_from_env();
            descriptor.backends = backends;
            let instance = wgpu::Instance::new(descriptor);
            pollster::block_on(instance.request_adapter(&wgpu::RequestAdapterOptions {
                power_preference: wgpu::PowerPreference::HighPerformance,
                ..Default::default()
            }))
        };
        let adapter = request(wgpu::Backends::VULKAN).or_else(|_| request(wgpu::Backends::GL)).map_err(no_adapter)?;
        let info = adapter.get_info();
        let (device, queue) = pollster::block_on(adapter.request_device(&wgpu::DeviceDescriptor {
            label: Some("volt offscreen"),
            required_limits: wgpu::Limits::downlevel_defaults().using_resolution(adapter.limits()),
            ..Default::default()
        }))
        .map_err(no_adapter)?;
        let target = |format, usage| {
            device.create_texture(&wgpu::TextureDescriptor {
                label: Some("volt offscreen"),
                size: wgpu::Extent3d { width, height, depth_or_array_layers: 1 },
                mip_level_count: 1,
                sample_count: 1,
                dimension: wgpu::TextureDimension::D2,
                format,
                usage,
                view_formats: &[],
            })
        };
        let color = target(COLOR_FORMAT, wgpu::TextureUsages::RENDER_ATTACHMENT | wgpu::TextureUsages::COPY_SRC);
        let depth = target(DEPTH_FORMAT, wgpu::TextureUsages::RENDER_ATTACHMENT);
        let padded_row_bytes =
            (width * 4).div_ceil(wgpu::COPY_BYTES_PER_ROW_ALIGNMENT) * wgpu::COPY_BYTES_PER_ROW_ALIGNMENT;
        let readback = device.create_buffer(&wgpu::BufferDescriptor {
            label: Some("volt offscreen readback"),
            size: padded_row_bytes as u64 * height as u64,
            usage: wgpu::BufferUsages::COPY_DST | wgpu::BufferUsages::MAP_READ,
            mapped_at_creation: false,
        });
        let renderer = SceneRenderer::new(&device, COLOR_FORMAT);
        Ok(Offscreen {
            adapter: format!("{} ({:?})", info.name, info.backend),
            device,
            queue,
            renderer,
            color,
            depth,
            readback,
            width,
            height,
            padded_row_bytes,
        })
    }

    /// One frame of `primitives` seen through `view_proj`, as RGB pixels.
    pub fn render(
        &mut self,
        primitives: &[Primitive],
        view_proj: &nalgebra::Matrix4<f64>,
    ) -> Result<image::RgbImage, RenderError> {
        let color_view = self.color.create_view(&Default::default());
        let depth_view = self.depth.create_view(&Default::default());
        let mut encoder = self.device.create_command_encoder(&Default::default());
        self.renderer.encode(
            &self.device,
            &self.queue,
            &mut encoder,
            &color_view,
            &depth_view,
            BACKGROUND,
            primitives,
            matrix_f32(view_proj),
        );
        encoder.copy_texture_to_buffer(
            self.color.as_image_copy(),
            wgpu::TexelCopyBufferInfo {
                buffer: &self.readback,
                layout: wgpu::TexelCopyBufferLayout {
                    offset: 0,
                    bytes_per_row: Some(self.padded_row_bytes),
                    rows_per_image: Some(self.height),
                },
            },
            wgpu::Extent3d { width: self.width, height: self.height, depth_or_array_layers: 1 },
        );
        self.queue.submit([encoder.finish()]);
        let slice = self.readback.slice(..);
        let (sender, receiver) = std::sync::mpsc::channel();
        slice.map_async(wgpu::MapMode::Read, move |result| {
            let _ = sender.send(result);
        });
        self.device.poll(wgpu::PollType::Wait { submission_index: None, timeout: None }).map_err(failed)?;
        receiver.recv().map_err(failed)?.map_err(failed)?;
        let mut rgb = Vec::with_capacity((self.width * self.height * 3) as usize);
        {
            let data = slice.get_mapped_range().map_err(failed)?;
            for row in data.chunks(self.padded_row_bytes as usize) {
                for pixel in row[..(self.width * 4) as usize].chunks_exact(4) {
                    rgb.extend_from_slice(&pixel[..3]);
                }
            }
        }
        self.readback.unmap();
        Ok(image::RgbImage::from_raw(self.width, self.height, rgb).expect("frame size"))
    }

    /// [`Offscreen::render`] encoded as JPEG at [`CAMERA_JPEG_QUALITY`].
    pub fn render_jpeg(
        &mut self,
        primitives: &[Primitive],
        view_proj: &nalgebra::Matrix4<f64>,
    ) -> Result<Vec<u8>, RenderError> {
        let image = self.render(primitives, view_proj)?;
        let mut jpeg = Vec::new();
        image::codecs::jpeg::JpegEncoder::new_with_quality(&mut jpeg, CAMERA_JPEG_QUALITY)
            .encode_image(&image)
            .map_err(|e| RenderError::Encode(e.to_string()))?;
        Ok(jpeg)
    }

    /// Every camera's JPEG view of every frame of a recorded run: frame k has the arm at
    /// `states[k]` (7 joints, then the gripper's width in m) and the task's objects at
    /// `object_poses[k]` (the layout's order). Returns one list of frames per camera.
    pub fn render_run_jpegs(
        &mut self,
        layout: &Layout,
        states: &[[f64; JOINTS + 1]],
        object_poses: &[Vec<Isometry3<f64>>],
        cameras: &[CameraSpec],
    ) -> Result<Vec<Vec<Vec<u8>>>, RenderError> {
        if states.len() != object_poses.len() {
            return Err(RenderError::Failed(format!(
                "{} arm states but {} sets of object poses",
                states.len(),
                object_poses.len()
            )));
        }
        let mut jpegs = vec![Vec::with_capacity(states.len()); cameras.len()];
        for (state, poses) in states.iter().zip(object_poses) {
            let q: [f64; JOINTS] = state[..JOINTS].try_into().expect("JOINTS + 1 values");
            let mut primitives = table_primitives(layout, poses);
            primitives.extend(arm_primitives(&q, state[JOINTS]));
            let tcp = hand_pose(&q);
            for (camera, out) in cameras.iter().zip(&mut jpegs) {
                out.push(self.render_jpeg(&primitives, &view_projection(camera, &tcp))?);
            }
        }
        Ok(jpegs)
    }
}
