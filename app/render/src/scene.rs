//! The wgpu renderer of the simulated tabletop: the unit solids of `volt_core::sim::view`
//! (cube, cylinder, sphere) as instanced meshes, lit by one directional light, into any colour
//! target with a depth buffer. The editor's physics view draws with it through an egui paint
//! callback; the native runner draws the demos' cameras with it offscreen.

use volt_core::sim::view::{Primitive, Solid};
use wgpu::util::DeviceExt;

/// The depth buffer's format.
pub const DEPTH_FORMAT: wgpu::TextureFormat = wgpu::TextureFormat::Depth32Float;

const SHADER: &str = r#"
struct Uniforms {
    view_proj: mat4x4<f32>,
    // xyz: towards the light; w: 1 to write sRGB-encoded values into a plain (non-sRGB) target.
    light_dir: vec4<f32>,
};
@group(0) @binding(0) var<uniform> u: Uniforms;

struct VertexIn {
    @location(0) position: vec3<f32>,
    @location(1) normal: vec3<f32>,
    @location(2) r0: vec4<f32>,
    @location(3) r1: vec4<f32>,
    @location(4) r2: vec4<f32>,
    @location(5) translation: vec4<f32>,
    @location(6) scale: vec4<f32>,
    @location(7) color: vec4<f32>,
};

struct VertexOut {
    @builtin(position) clip: vec4<f32>,
    @location(0) normal: vec3<f32>,
    @location(1) color: vec3<f32>,
};

@vertex
fn vs_main(v: VertexIn) -> VertexOut {
    let rotation = mat3x3<f32>(v.r0.xyz, v.r1.xyz, v.r2.xyz);
    let world = rotation * (v.position * v.scale.xyz) + v.translation.xyz;
    var out: VertexOut;
    out.clip = u.view_proj * vec4<f32>(world, 1.0);
    out.normal = normalize(rotation * (v.normal / v.scale.xyz));
    out.color = v.color.rgb;
    return out;
}

@fragment
fn fs_main(v: VertexOut) -> @location(0) vec4<f32> {
    let light = max(dot(normalize(v.normal), u.light_dir.xyz), 0.0);
    let linear = v.color * (0.35 + 0.65 * light);
    if (u.light_dir.w > 0.5) {
        let low = linear * 12.92;
        let high = 1.055 * pow(linear, vec3<f32>(1.0 / 2.4)) - 0.055;
        return vec4<f32>(select(high, low, linear <= vec3<f32>(0.0031308)), 1.0);
    }
    return vec4<f32>(linear, 1.0);
}
"#;

/// Floats per vertex: position and normal.
const VERTEX_FLOATS: usize = 6;
/// Floats per instance: three rotation columns, translation, scale, colour (vec4 each).
const INSTANCE_FLOATS: usize = 24;

struct Mesh {
    vertices: wgpu::Buffer,
    indices: wgpu::Buffer,
    index_count: u32,
}

/// Vertices (position, normal) and triangle indices of a unit solid.
pub fn unit_mesh(solid: Solid) -> (Vec<f32>, Vec<u32>) {
    let (mut v, mut i) = (Vec::new(), Vec::new());
    let push = |v: &mut Vec<f32>, p: [f32; 3], n: [f32; 3]| {
        v.extend_from_slice(&p);
        v.extend_from_slice(&n);
    };
    match solid {
        Solid::Cube => {
            for axis in 0..3 {
                for sign in [-1.0f32, 1.0] {
                    let base = (v.len() / VERTEX_FLOATS) as u32;
                    let (a, b) = ((axis + 1) % 3, (axis + 2) % 3);
                    for (s, t) in [(-1.0, -1.0), (1.0, -1.0), (1.0, 1.0), (-1.0, 1.0)] {
                        let mut p = [0.0f32; 3];
                        let mut n = [0.0f32; 3];
                        p[axis] = sign;
                        p[a] = s;
                        p[b] = t * sign;
                        n[axis] = sign;
                        push(&mut v, p, n);
                    }
                    i.extend_from_slice(&[base, base + 1, base + 2, base, base + 2, base + 3]);
                }
            }
        }
        Solid::Cylinder => {
            const SEGMENTS: u32 = 24;
            for k in 0..=SEGMENTS {
                let angle = k as f32 / SEGMENTS as f32 * std::f32::consts::TAU;
                let (x, y) = (angle.cos(), angle.sin());
                push(&mut v, [x, y, -1.0], [x, y, 0.0]);
                push(&mut v, [x, y, 1.0], [x, y, 0.0]);
            }
            for k in 0..SEGMENTS {
                let a = 2 * k;
                i.extend_from_slice(&[a, a + 2, a + 3, a, a + 3, a + 1]);
            }
            for (z, sign) in [(-1.0f32, -1.0f32), (1.0, 1.0)] {
                let centre = (v.len() / VERTEX_FLOATS) as u32;
                push(&mut v, [0.0, 0.0, z], [0.0, 0.0, sign]);
                for k in 0..=SEGMENTS {
                    let angle = k as f32 / SEGMENTS as f32 * std::f32::consts::TAU;
                    push(&mut v, [angle.cos(), angle.sin(), z], [0.0, 0.0, sign]);
                }
                for k in 0..SEGMENTS {
                    let (a, b) = (centre + 1 + k, centre + 2 + k);
                    if sign > 0.0 {
                        i.extend_from_slice(&[centre, a, b]);
                    } else {
                        i.extend_from_slice(&[centre, b, a]);
                    }
                }
            }
        }
        Solid::Sphere => {
            const RINGS: u32 = 12;
            const SEGMENTS: u32 = 18;
            for r in 0..=RINGS {
                let polar = r as f32 / RINGS as f32 * std::f32::consts::PI;
                for s in 0..=SEGMENTS {
                    let azimuth = s as f32 / SEGMENTS as f32 * std::f32::consts::TAU;
                    let p = [polar.sin() * azimuth.cos(), polar.sin() * azimuth.sin(), polar.cos()];
                    push(&mut v, p, p);
                }
            }
            for r in 0..RINGS {
                for s in 0..SEGMENTS {
                    let a = r * (SEGMENTS + 1) + s;
                    let b = a + SEGMENTS + 1;
                    i.extend_from_slice(&[a, b, b + 1, a, b + 1, a + 1]);
                }
            }
        }
    }
    (v, i)
}

/// One primitive as instance data.
fn instance(p: &Primitive) -> [f32; INSTANCE_FLOATS] {
    let r = p.rotation.to_rotation_matrix();
    let m = r.matrix();
    let mut out = [0.0f32; INSTANCE_FLOATS];
    for c in 0..3 {
        for row in 0..3 {
            out[c * 4 + row] = m[(row, c)] as f32;
        }
    }
    for k in 0..3 {
        out[12 + k] = p.translation_m[k] as f32;
        out[16 + k] = p.scale_m[k] as f32;
        out[20 + k] = p.color[k];
    }
    out[23] = 1.0;
    out
}

/// The pipeline, the unit meshes and the per-frame buffers.
pub struct SceneRenderer {
    /// The target's format: a non-sRGB one gets sRGB-encoded values from the shader.
    color_format: wgpu::TextureFormat,
    pipeline: wgpu::RenderPipeline,
    uniforms: wgpu::Buffer,
    bind_group: wgpu::BindGroup,
    meshes: Vec<(Solid, Mesh)>,
    /// Per solid: its instance buffer and count, filled by [`SceneRenderer::prepare`].
    instances: Vec<(Solid, Option<wgpu::Buffer>, u32)>,
}

impl SceneRenderer {
    /// A renderer drawing into targets of `color_format` with a [`DEPTH_FORMAT`] depth buffer.
    pub fn new(device: &wgpu::Device, color_format: wgpu::TextureFormat) -> Self {
        let shader = device.create_shader_module(wgpu::ShaderModuleDescriptor {
            label: Some("volt scene"),
            source: wgpu::ShaderSource::Wgsl(SHADER.into()),
        });
        let uniforms = device.create_buffer(&wgpu::BufferDescriptor {
            label: Some("volt scene uniforms"),
            size: 80,
            usage: wgpu::BufferUsages::UNIFORM | wgpu::BufferUsages::COPY_DST,
            mapped_at_creation: false,
        });
        let layout = device.create_bind_group_layout(&wgpu::BindGroupLayoutDescriptor {
            label: Some("volt scene uniforms"),
            entries: &[wgpu::BindGroupLayoutEntry {
                binding: 0,
                visibility: wgpu::ShaderStages::VERTEX_FRAGMENT,
                ty: wgpu::BindingType::Buffer {
                    ty: wgpu::BufferBindingType::Uniform,
                    has_dynamic_offset: false,
                    min_binding_size: None,
                },
                count: None,
            }],
        });
        let bind_group = device.create_bind_group(&wgpu::BindGroupDescriptor {
            label: Some("volt scene uniforms"),
            layout: &layout,
            entries: &[wgpu::BindGroupEntry { binding: 0, resource: uniforms.as_entire_binding() }],
        });
        let pipeline_layout = device.create_pipeline_layout(&wgpu::PipelineLayoutDescriptor {
            label: Some("volt scene"),
            bind_group_layouts: &[Some(&layout)],
            immediate_size: 0,
        });
        let float4 = |location: u32, offset: u64| wgpu::VertexAttribute {
            format: wgpu::VertexFormat::Float32x4,
            offset,
            shader_location: location,
        };
        let vertex_attributes = [
            wgpu::VertexAttribute { format: wgpu::VertexFormat::Float32x3, offset: 0, shader_location: 0 },
            wgpu::VertexAttribute { format: wgpu::VertexFormat::Float32x3, offset: 12, shader_location: 1 },
        ];
        let instance_attributes: Vec<wgpu::VertexAttribute> = (0..6).map(|k| float4(2 + k, 16 * k as u64)).collect();
        let pipeline = device.create_render_pipeline(&wgpu::RenderPipelineDescriptor {
            label: Some("volt scene"),
            layout: Some(&pipeline_layout),
            vertex: wgpu::VertexState {
                module: &shader,
                entry_point: Some("vs_main"),
                compilation_options: Default::default(),
                buffers: &[
                    Some(wgpu::VertexBufferLayout {
                        array_stride: (VERTEX_FLOATS * 4) as u64,
                        step_mode: wgpu::VertexStepMode::Vertex,
                        attributes: &vertex_attributes,
                    }),
                    Some(wgpu::VertexBufferLayout {
                        array_stride: (INSTANCE_FLOATS * 4) as u64,
                        step_mode: wgpu::VertexStepMode::Instance,
                        attributes: &instance_attributes,
                    }),
                ],
            },
            primitive: wgpu::PrimitiveState {
                topology: wgpu::PrimitiveTopology::TriangleList,
                front_face: wgpu::FrontFace::Ccw,
                cull_mode: None,
                ..Default::default()
            },
            depth_stencil: Some(wgpu::DepthStencilState {
                format: DEPTH_FORMAT,
                depth_write_enabled: Some(true),
                depth_compare: Some(wgpu::CompareFunction::Less),
                stencil: Default::default(),
                bias: Default::default(),
            }),
            multisample: wgpu::MultisampleState::default(),
            fragment: Some(wgpu::FragmentState {
                module: &shader,
                entry_point: Some("fs_main"),
                compilation_options: Default::default(),
                targets: &[Some(wgpu::ColorTargetState {
                    format: color_format,
                    blend: None,
                    write_mask: wgpu::ColorWrites::ALL,
                })],
            }),
            multiview_mask: None,
            cache: None,
        });
        let meshes = [Solid::Cube, Solid::Cylinder, Solid::Sphere]
            .into_iter()
            .map(|solid| {
                let (vertices, indices) = unit_mesh(solid);
                let mesh = Mesh {
                    vertices: device.create_buffer_init(&wgpu::util::BufferInitDescriptor {
                        label: Some("volt scene vertices"),
                        contents: bytemuck::cast_slice(&vertices),
                        usage: wgpu::BufferUsages::VERTEX,
                    }),
                    indices: device.create_buffer_init(&wgpu::util::BufferInitDescriptor {
                        label: Some("volt scene indices"),
                        contents: bytemuck::cast_slice(&indices),
                        usage: wgpu::BufferUsages::INDEX,
                    }),
                    index_count: indices.len() as u32,
                };
                (solid, mesh)
            })
            .collect();
        SceneRenderer { pipeline, uniforms, bind_group, meshes, instances: Vec::new(), color_format }
    }

    /// Uploads the primitives and the camera (`view_proj`, column-major) for the next draw.
    pub fn prepare(
        &mut self,
        device: &wgpu::Device,
        queue: &wgpu::Queue,
        primitives: &[Primitive],
        view_proj: [f32; 16],
    ) {
        let light = nalgebra::Vector3::new(0.4f32, -0.3, 0.85).normalize();
        let mut uniform = view_proj.to_vec();
        let encode = if self.color_format.is_srgb() { 0.0 } else { 1.0 };
        uniform.extend_from_slice(&[light.x, light.y, light.z, encode]);
        queue.write_buffer(&self.uniforms, 0, bytemuck::cast_slice(&uniform));
        self.instances = [Solid::Cube, Solid::Cylinder, Solid::Sphere]
            .into_iter()
            .map(|solid| {
                let data: Vec<f32> = primitives.iter().filter(|p| p.solid == solid).flat_map(instance).collect();
                let count = (data.len() / INSTANCE_FLOATS) as u32;
                let buffer = (count > 0).then(|| {
                    device.create_buffer_init(&wgpu::util::BufferInitDescriptor {
                        label: Some("volt scene instances"),
                        contents: bytemuck::cast_slice(&data),
                        usage: wgpu::BufferUsages::VERTEX,
                    })
                });
                (solid, buffer, count)
            })
            .collect();
    }

    /// Uploads `primitives` and records their drawing into `color` (cleared to `background`)
    /// with the depth buffer `depth` (of [`DEPTH_FORMAT`]).
    #[allow(clippy::too_many_arguments)]
    pub fn encode(
        &mut self,
        device: &wgpu::Device,
        queue: &wgpu::Queue,
        encoder: &mut wgpu::CommandEncoder,
        color: &wgpu::TextureView,
        depth: &wgpu::TextureView,
        background: wgpu::Color,
        primitives: &[Primitive],
        view_proj: [f32; 16],
    ) {
        self.prepare(device, queue, primitives, view_proj);
        let mut pass = encoder.begin_render_pass(&wgpu::RenderPassDescriptor {
            label: Some("volt scene"),
            color_attachments: &[Some(wgpu::RenderPassColorAttachment {
                view: color,
                depth_slice: None,
                resolve_target: None,
                ops: wgpu::Operations { load: wgpu::LoadOp::Clear(background), store: wgpu::StoreOp::Store },
            })],
            depth_stencil_attachment: Some(wgpu::RenderPassDepthStencilAttachment {
                view: depth,
                depth_ops: Some(wgpu::Operations { load: wgpu::LoadOp::Clear(1.0), store: wgpu::StoreOp::Store }),
                stencil_ops: None,
            }),
            timestamp_writes: None,
            occlusion_query_set: None,
            multiview_mask: None,
        });
        self.paint(&mut pass);
    }

    /// Draws what [`SceneRenderer::prepare`] uploaded.
    pub fn paint(&self, pass: &mut wgpu::RenderPass<'_>) {
        pass.set_pipeline(&self.pipeline);
        pass.set_bind_group(0, &self.bind_group, &[]);
        for (solid, buffer, count) in &self.instances {
            let (Some(buffer), Some((_, mesh))) = (buffer, self.meshes.iter().find(|(s, _)| s == solid)) else {
                continue;
            };
            pass.set_vertex_buffer(0, mesh.vertices.slice(..));
            pass.set_vertex_buffer(1, buffer.slice(..));
            pass.set_index_buffer(mesh.indices.slice(..), wgpu::IndexFormat::Uint32);
            pass.draw_indexed(0..mesh.index_count, 0, 0..*count);
        }
    }
}

/// A column-major `f32` matrix from the core's `f64` one.
pub fn matrix_f32(m: &nalgebra::Matrix4<f64>) -> [f32; 16] {
    let mut out = [0.0f32; 16];
    for (k, v) in m.as_slice().iter().enumerate() {
        out[k] = *v as f32;
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn unit_meshes_are_closed_and_on_the_unit_solids() {
        for solid in [Solid::Cube, Solid::Cylinder, Solid::Sphere] {
            let (v, i) = unit_mesh(solid);
            let n = (v.len() / VERTEX_FLOATS) as u32;
            assert!(i.iter().all(|k| *k < n), "{solid:?}");
            assert_eq!(i.len() % 3, 0);
            for p in v.chunks(VERTEX_FLOATS) {
                let (x, y, z) = (p[0], p[1], p[2]);
                let on = match solid {
                    Solid::Cube => x.abs().max(y.abs()).max(z.abs()),
                    Solid::Cylinder => (x * x + y * y).sqrt().max(z.abs()),
                    Solid::Sphere => (x * x + y * y + z * z).sqrt(),
                };
                assert!(on <= 1.0 + 1e-5, "{solid:?}: {p:?}");
                let normal = (p[3] * p[3] + p[4] * p[4] + p[5] * p[5]).sqrt();
                assert!((normal - 1.0).abs() < 1e-5, "{solid:?}: unit normals");
            }
        }
    }
}
