//! The ONNX exporter of the denoising network (burn imports ONNX but cannot write it): the
//! protobuf messages of onnx.proto that a model needs, declared with prost (field numbers from
//! the ONNX spec), and a graph written after `model.rs` at opset 23, with the weights as
//! initializers and the policy's spec (shapes, normalisers) in the metadata.
//!
//! The graph is shaped for ONNX Runtime's CPU kernels: the action tokens and the condition
//! encoder's tokens run as [B·tokens, d] matrices, so every linear layer is one Gemm with its
//! bias, and each attention block is opset 23's fused `Attention` (heads split inside, the
//! mask as an additive bias) instead of Reshape/Transpose/MatMul/Softmax chains.
//!
//! Inputs: `sample` [B, H, A], `timestep` [B], `obs` [B, To, S], `images`
//! [B, To, cameras, 3, h, w] (image path only), `future` [B, F, A], `future_on` [B];
//! output `epsilon` [B, H, A]. B is dynamic.

use burn::prelude::*;
use prost::Message;

use super::model::{causal_bias, memory_bias, Attention, DecoderLayer, Denoiser, CONV_KERNELS, LAYER_NORM_EPSILON};
use super::PolicySpec;

/// Opset 23 is the first with the fused `Attention` operator.
pub const OPSET: i64 = 23;
/// ONNX IR version 11 goes with opset 23.
pub const IR_VERSION: i64 = 11;
/// The network's one output: the predicted noise, [batch, prediction horizon, actions].
pub const OUTPUT: &str = "epsilon";
const FLOAT: i32 = 1;
const INT64: i32 = 7;

#[derive(Clone, PartialEq, Message)]
pub struct ModelProto {
    #[prost(int64, tag = "1")]
    pub ir_version: i64,
    #[prost(string, tag = "2")]
    pub producer_name: String,
    #[prost(string, tag = "3")]
    pub producer_version: String,
    #[prost(string, tag = "6")]
    pub doc_string: String,
    #[prost(message, optional, tag = "7")]
    pub graph: Option<GraphProto>,
    #[prost(message, repeated, tag = "8")]
    pub opset_import: Vec<OperatorSetIdProto>,
    #[prost(message, repeated, tag = "14")]
    pub metadata_props: Vec<StringStringEntryProto>,
}

#[derive(Clone, PartialEq, Message)]
pub struct OperatorSetIdProto {
    #[prost(string, tag = "1")]
    pub domain: String,
    #[prost(int64, tag = "2")]
    pub version: i64,
}

#[derive(Clone, PartialEq, Message)]
pub struct StringStringEntryProto {
    #[prost(string, tag = "1")]
    pub key: String,
    #[prost(string, tag = "2")]
    pub value: String,
}

#[derive(Clone, PartialEq, Message)]
pub struct GraphProto {
    #[prost(message, repeated, tag = "1")]
    pub node: Vec<NodeProto>,
    #[prost(string, tag = "2")]
    pub name: String,
    #[prost(message, repeated, tag = "5")]
    pub initializer: Vec<TensorProto>,
    #[prost(message, repeated, tag = "11")]
    pub input: Vec<ValueInfoProto>,
    #[prost(message, repeated, tag = "12")]
    pub output: Vec<ValueInfoProto>,
}

#[derive(Clone, PartialEq, Message)]
pub struct NodeProto {
    #[prost(string, repeated, tag = "1")]
    pub input: Vec<String>,
    #[prost(string, repeated, tag = "2")]
    pub output: Vec<String>,
    #[prost(string, tag = "3")]
    pub name: String,
    #[prost(string, tag = "4")]
    pub op_type: String,
    #[prost(message, repeated, tag = "5")]
    pub attribute: Vec<AttributeProto>,
}

#[derive(Clone, PartialEq, Message)]
pub struct AttributeProto {
    #[prost(string, tag = "1")]
    pub name: String,
    #[prost(float, tag = "2")]
    pub f: f32,
    #[prost(int64, tag = "3")]
    pub i: i64,
    #[prost(int64, repeated, tag = "8")]
    pub ints: Vec<i64>,
    /// AttributeType: FLOAT 1, INT 2, INTS 7.
    #[prost(int32, tag = "20")]
    pub r#type: i32,
}

#[derive(Clone, PartialEq, Message)]
pub struct TensorProto {
    #[prost(int64, repeated, tag = "1")]
    pub dims: Vec<i64>,
    #[prost(int32, tag = "2")]
    pub data_type: i32,
    #[prost(string, tag = "8")]
    pub name: String,
    #[prost(bytes = "vec", tag = "9")]
    pub raw_data: Vec<u8>,
}

#[derive(Clone, PartialEq, Message)]
pub struct ValueInfoProto {
    #[prost(string, tag = "1")]
    pub name: String,
    #[prost(message, optional, tag = "2")]
    pub r#type: Option<TypeProto>,
}

#[derive(Clone, PartialEq, Message)]
pub struct TypeProto {
    #[prost(message, optional, tag = "1")]
    pub tensor_type: Option<TensorTypeProto>,
}

#[derive(Clone, PartialEq, Message)]
pub struct TensorTypeProto {
    #[prost(int32, tag = "1")]
    pub elem_type: i32,
    #[prost(message, optional, tag = "2")]
    pub shape: Option<TensorShapeProto>,
}

#[derive(Clone, PartialEq, Message)]
pub struct TensorShapeProto {
    #[prost(message, repeated, tag = "1")]
    pub dim: Vec<Dimension>,
}

#[derive(Clone, PartialEq, Message)]
pub struct Dimension {
    #[prost(int64, optional, tag = "1")]
    pub dim_value: Option<i64>,
    #[prost(string, optional, tag = "2")]
    pub dim_param: Option<String>,
}

/// An attribute of a node.
enum Attr {
    Int(&'static str, i64),
    Ints(&'static str, Vec<i64>),
    Float(&'static str, f32),
}

impl Attr {
    fn proto(self) -> AttributeProto {
        match self {
            Attr::Int(name, i) => AttributeProto { name: name.into(), i, r#type: 2, ..Default::default() },
            Attr::Ints(name, ints) => AttributeProto { name: name.into(), ints, r#type: 7, ..Default::default() },
            Attr::Float(name, f) => AttributeProto { name: name.into(), f, r#type: 1, ..Default::default() },
        }
    }
}

/// A graph under construction: every value gets a fresh name.
struct Graph {
    nodes: Vec<NodeProto>,
    initializers: Vec<TensorProto>,
    count: usize,
}

impl Graph {
    fn fresh(&mut self, hint: &str) -> String {
        self.count += 1;
        format!("{hint}_{}", self.count)
    }

    fn node(&mut self, op: &str, inputs: &[&str], attrs: Vec<Attr>) -> String {
        let output = self.fresh(&op.to_lowercase());
        self.nodes.push(NodeProto {
            input: inputs.iter().map(|s| s.to_string()).collect(),
            output: vec![output.clone()],
            name: format!("{op}_{}", self.count),
            op_type: op.into(),
            attribute: attrs.into_iter().map(Attr::proto).collect(),
        });
        output
    }

    /// Gives the value `from` (a node's output) the graph-level name `to`.
    fn rename(&mut self, from: &str, to: &str) {
        for node in &mut self.nodes {
            for output in node.output.iter_mut().filter(|o| o.as_str() == from) {
                *output = to.to_string();
            }
        }
    }

    fn floats(&mut self, name: &str, dims: &[usize], values: &[f32]) -> String {
        assert_eq!(dims.iter().product::<usize>(), values.len(), "initializer {name}");
        let name = self.fresh(name);
        self.initializers.push(TensorProto {
            dims: dims.iter().map(|d| *d as i64).collect(),
            data_type: FLOAT,
            name: name.clone(),
            raw_data: values.iter().flat_map(|v| v.to_le_bytes()).collect(),
        });
        name
    }

    fn ints(&mut self, name: &str, values: &[i64]) -> String {
        let name = self.fresh(name);
        self.initializers.push(TensorProto {
            dims: vec![values.len() as i64],
            data_type: INT64,
            name: name.clone(),
            raw_data: values.iter().flat_map(|v| v.to_le_bytes()).collect(),
        });
        name
    }

    fn scalar(&mut self, value: f32) -> String {
        self.floats("const", &[], &[value])
    }

    fn tensor<const D: usize>(&mut self, name: &str, tensor: Tensor<D>) -> String {
        let dims = tensor.dims();
        let values = tensor.into_data().convert::<f32>().try_to_vec::<f32>().expect("f32 weights");
        self.floats(name, &dims, &values)
    }

    fn reshape(&mut self, x: &str, shape: &[i64]) -> String {
        let shape = self.ints("shape", shape);
        self.node("Reshape", &[x, &shape], vec![])
    }

    /// A linear layer on a tensor of any rank (MatMul, then the bias added).
    fn linear(&mut self, x: &str, layer: &burn::nn::Linear) -> String {
        let weight = self.tensor("weight", layer.weight.val());
        let y = self.node("MatMul", &[x, &weight], vec![]);
        match &layer.bias {
            Some(bias) => {
                let bias = self.tensor("bias", bias.val());
                self.node("Add", &[&y, &bias], vec![])
            }
            None => y,
        }
    }

    /// A linear layer on a matrix [rows, d_in]: one Gemm with the bias (burn's weight is
    /// [d_in, d_out], Gemm's B as it is).
    fn gemm(&mut self, x: &str, layer: &burn::nn::Linear) -> String {
        let weight = self.tensor("weight", layer.weight.val());
        let mut inputs = vec![x.to_string(), weight];
        if let Some(bias) = &layer.bias {
            inputs.push(self.tensor("bias", bias.val()));
        }
        let refs: Vec<&str> = inputs.iter().map(|s| s.as_str()).collect();
        self.node("Gemm", &refs, vec![])
    }

    fn layer_norm(&mut self, x: &str, norm: &burn::nn::LayerNorm) -> String {
        let gamma = self.tensor("gamma", norm.gamma.val());
        let beta = match &norm.beta {
            Some(beta) => self.tensor("beta", beta.val()),
            None => {
                let d = norm.gamma.val().dims()[0];
                self.floats("beta", &[d], &vec![0.0; d])
            }
        };
        self.node(
            "LayerNormalization",
            &[x, &gamma, &beta],
            vec![Attr::Int("axis", -1), Attr::Float("epsilon", LAYER_NORM_EPSILON as f32)],
        )
    }

    /// GELU, exact: 0.5·x·(1 + erf(x/√2)).
    fn gelu(&mut self, x: &str) -> String {
        let root2 = self.scalar(std::f32::consts::SQRT_2);
        let scaled = self.node("Div", &[x, &root2], vec![]);
        let erf = self.node("Erf", &[&scaled], vec![]);
        let one = self.scalar(1.0);
        let plus = self.node("Add", &[&erf, &one], vec![]);
        let product = self.node("Mul", &[x, &plus], vec![]);
        let half = self.scalar(0.5);
        self.node("Mul", &[&product, &half], vec![])
    }

    /// Mish: x·tanh(softplus(x)).
    fn mish(&mut self, x: &str) -> String {
        let softplus = self.node("Softplus", &[x], vec![]);
        let tanh = self.node("Tanh", &[&softplus], vec![]);
        self.node("Mul", &[x, &tanh], vec![])
    }

    /// Multi-head attention of `x` [B·L, d] (L tokens a sample) to `memory` [B·S, d] (S a
    /// sample) with the additive `bias` [L, S]: the projections as Gemms on the token matrices,
    /// then opset 23's `Attention` on [B, tokens, d] (it splits the heads and scales by
    /// 1/√(d / heads), as the burn model does); the result [B·L, d].
    fn attention(
        &mut self,
        x: &str,
        memory: &str,
        bias: &str,
        attention: &Attention,
        tokens: (usize, usize),
    ) -> String {
        let width = attention.query.weight.val().dims()[1] as i64;
        let heads = attention.heads as i64;
        let (len, mem_len) = (tokens.0 as i64, tokens.1 as i64);
        let q = self.gemm(x, &attention.query);
        let q = self.reshape(&q, &[-1, len, width]);
        let k = self.gemm(memory, &attention.key);
        let k = self.reshape(&k, &[-1, mem_len, width]);
        let v = self.gemm(memory, &attention.value);
        let v = self.reshape(&v, &[-1, mem_len, width]);
        let out = self.node(
            "Attention",
            &[&q, &k, &v, bias],
            vec![Attr::Int("q_num_heads", heads), Attr::Int("kv_num_heads", heads)],
        );
        let out = self.reshape(&out, &[-1, width]);
        self.gemm(&out, &attention.output)
    }

    /// One decoder layer on the action tokens `x` [B·H, d] with the condition `memory` [B·T, d].
    fn decoder_layer(
        &mut self,
        x: &str,
        memory: &str,
        biases: (&str, &str),
        layer: &DecoderLayer,
        tokens: (usize, usize),
    ) -> String {
        let (horizon, condition) = tokens;
        let h = self.layer_norm(x, &layer.norm_self);
        let a = self.attention(&h, &h, biases.0, &layer.self_attention, (horizon, horizon));
        let x = self.node("Add", &[x, &a], vec![]);
        let h = self.layer_norm(&x, &layer.norm_cross);
        let a = self.attention(&h, memory, biases.1, &layer.cross_attention, (horizon, condition));
        let x = self.node("Add", &[&x, &a], vec![]);
        let h = self.layer_norm(&x, &layer.norm_feedforward);
        let h = self.gemm(&h, &layer.feedforward_in);
        let h = self.gelu(&h);
        let h = self.gemm(&h, &layer.feedforward_out);
        self.node("Add", &[&x, &h], vec![])
    }
}

fn value_info(name: &str, dims: &[Option<usize>]) -> ValueInfoProto {
    ValueInfoProto {
        name: name.into(),
        r#type: Some(TypeProto {
            tensor_type: Some(TensorTypeProto {
                elem_type: FLOAT,
                shape: Some(TensorShapeProto {
                    dim: dims
                        .iter()
                        .map(|d| match d {
                            Some(v) => Dimension { dim_value: Some(*v as i64), dim_param: None },
                            None => Dimension { dim_value: None, dim_param: Some("batch".into()) },
                        })
                        .collect(),
                }),
            }),
        }),
    }
}

/// The input names of an exported policy, in order.
pub fn input_names(spec: &PolicySpec) -> Vec<&'static str> {
    let mut names = vec!["sample", "timestep", "obs"];
    if spec.model.image.is_some() {
        names.push("images");
    }
    names.extend(["future", "future_on"]);
    names
}

/// The ONNX model of `model` (weights taken as they are: pass the EMA model).
pub fn export(model: &Denoiser, spec: &PolicySpec) -> Vec<u8> {
    let m = &spec.model;
    let d = m.width;
    let mut g = Graph { nodes: Vec::new(), initializers: Vec::new(), count: 0 };

    // Time token [B, 1, d].
    let frequencies = volt_core::policy_math::diffusion::timestep_frequencies(d);
    let frequencies = g.floats("frequencies", &[1, frequencies.len()], &frequencies);
    let t = g.reshape("timestep", &[-1, 1]);
    let angles = g.node("MatMul", &[&t, &frequencies], vec![]);
    let sin = g.node("Sin", &[&angles], vec![]);
    let cos = g.node("Cos", &[&angles], vec![]);
    let time = g.node("Concat", &[&sin, &cos], vec![Attr::Int("axis", 1)]);
    let time = g.reshape(&time, &[-1, 1, d as i64]);

    // Observation tokens [B, To, d].
    let obs = match (&model.image_encoder, &m.image) {
        (Some(encoder), Some(image)) => {
            let x = g.reshape("images", &[-1, 3, image.height_px as i64, image.width_px as i64]);
            let mut x = x;
            for (conv, (kernel, pad)) in [&encoder.conv1, &encoder.conv2, &encoder.conv3].into_iter().zip(CONV_KERNELS)
            {
                let weight = g.tensor("conv_weight", conv.weight.val());
                let mut inputs = vec![x.clone(), weight];
                if let Some(bias) = &conv.bias {
                    inputs.push(g.tensor("conv_bias", bias.val()));
                }
                let refs: Vec<&str> = inputs.iter().map(|s| s.as_str()).collect();
                let y = g.node(
                    "Conv",
                    &refs,
                    vec![
                        Attr::Ints("kernel_shape", vec![kernel as i64, kernel as i64]),
                        Attr::Ints("strides", vec![2, 2]),
                        Attr::Ints("pads", vec![pad as i64; 4]),
                    ],
                );
                x = g.node("Relu", &[&y], vec![]);
            }
            let pooled = g.node("GlobalAveragePool", &[&x], vec![]);
            let pooled = g.node("Flatten", &[&pooled], vec![Attr::Int("axis", 1)]);
            let features = g.linear(&pooled, &encoder.project);
            let features =
                g.reshape(&features, &[-1, m.obs_horizon as i64, (image.cameras.len() * image.features) as i64]);
            g.node("Concat", &["obs", &features], vec![Attr::Int("axis", 2)])
        }
        _ => "obs".to_string(),
    };
    let obs = g.linear(&obs, &model.obs_embedding);
    let mut tokens = vec![time, obs];
    if m.future_horizon > 0 {
        let on = g.reshape("future_on", &[-1, 1, 1]);
        let future = g.linear("future", &model.future_embedding);
        let future = g.node("Mul", &[&future, &on], vec![]);
        let one = g.scalar(1.0);
        let off = g.node("Sub", &[&one, &on], vec![]);
        let null = g.tensor("future_null", model.future_null.val());
        let null = g.node("Mul", &[&null, &off], vec![]);
        tokens.push(g.node("Add", &[&future, &null], vec![]));
    }
    let refs: Vec<&str> = tokens.iter().map(|s| s.as_str()).collect();
    let condition = g.node("Concat", &refs, vec![Attr::Int("axis", 1)]);
    let position = g.tensor("condition_position", model.condition_position.val());
    let condition = g.node("Add", &[&condition, &position], vec![]);
    // The encoder as matrices: [B·T, d].
    let condition = g.reshape(&condition, &[-1, d as i64]);
    let memory = g.gemm(&condition, &model.encoder_in);
    let memory = g.mish(&memory);
    let memory = g.gemm(&memory, &model.encoder_out);

    // Action tokens [B·H, d] and the decoder.
    let x = g.linear("sample", &model.action_embedding);
    let position = g.tensor("action_position", model.action_position.val());
    let x = g.node("Add", &[&x, &position], vec![]);
    let mut x = g.reshape(&x, &[-1, d as i64]);
    let h = m.pred_horizon;
    let self_bias = g.floats("causal_bias", &[h, h], &causal_bias(h));
    let cross_bias =
        g.floats("memory_bias", &[h, m.condition_tokens()], &memory_bias(h, m.obs_horizon, m.future_horizon));
    for layer in &model.layers {
        x = g.decoder_layer(&x, &memory, (&self_bias, &cross_bias), layer, (h, m.condition_tokens()));
    }
    let x = g.layer_norm(&x, &model.final_norm);
    let y = g.gemm(&x, &model.head);
    let y = g.reshape(&y, &[-1, h as i64, m.action_dim as i64]);
    g.rename(&y, OUTPUT);

    let mut inputs = vec![
        value_info("sample", &[None, Some(h), Some(m.action_dim)]),
        value_info("timestep", &[None]),
        value_info("obs", &[None, Some(m.obs_horizon), Some(m.obs_dim)]),
    ];
    if let Some(image) = &m.image {
        inputs.push(value_info(
            "images",
            &[
                None,
                Some(m.obs_horizon),
                Some(image.cameras.len()),
                Some(3),
                Some(image.height_px),
                Some(image.width_px),
            ],
        ));
    }
    inputs.push(value_info("future", &[None, Some(m.future_horizon), Some(m.action_dim)]));
    inputs.push(value_info("future_on", &[None]));
    let model_proto = ModelProto {
        ir_version: IR_VERSION,
        producer_name: "volt".into(),
        producer_version: env!("CARGO_PKG_VERSION").into(),
        doc_string: "VOLT-rs diffusion policy: the denoising transformer (ε-prediction); the DDIM loop runs outside"
            .into(),
        graph: Some(GraphProto {
            node: g.nodes,
            name: "volt_denoiser".into(),
            initializer: g.initializers,
            input: inputs,
            output: vec![value_info(OUTPUT, &[None, Some(h), Some(m.action_dim)])],
        }),
        opset_import: vec![OperatorSetIdProto { domain: String::new(), version: OPSET }],
        metadata_props: vec![StringStringEntryProto {
            key: PolicySpec::ONNX_KEY.into(),
            value: serde_json::to_string(spec).expect("the spec serialises"),
        }],
    };
    model_proto.encode_to_vec()
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::test_support::spec;

    #[test]
    fn every_linear_layer_of_the_decoder_is_a_gemm_and_every_attention_one_node() {
        let spec = spec();
        let model = Denoiser::new(&spec.model, &Device::default()).unwrap();
        let proto = ModelProto::decode(export(&model, &spec).as_slice()).unwrap();
        assert_eq!((proto.ir_version, proto.opset_import[0].version), (IR_VERSION, OPSET));
        let graph = proto.graph.unwrap();
        let count = |op: &str| graph.node.iter().filter(|n| n.op_type == op).count();
        let layers = spec.model.layers;
        // Per layer: q, k, v, output of both attentions and the feed-forward's two; the
        // encoder's two and the head.
        assert_eq!(count("Gemm"), layers * 10 + 3);
        assert_eq!(count("Attention"), layers * 2);
        assert_eq!((count("Transpose"), count("Softmax")), (0, 0));
        assert_eq!(graph.output[0].name, OUTPUT);
    }
}
