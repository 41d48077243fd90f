//! ONNX writing, by hand over the prost types that `tract_onnx::pb` exposes (ONNX IR 8, opset
//! 17), and a tract runner for checks and timings.
//!
//! Why a writer of our own rather than `burn-onnx`'s exporter: that exporter is experimental and
//! moves a model's BatchNorm state when it runs; our graphs are a handful of standard ops (Gemm,
//! Relu, Add, Sub, Mul, Slice, Concat, Tanh; the set encoder adds Reshape, MatMul, ReduceSum,
//! ReduceMax, Max, Div, Softmax); folding BatchNorm into the preceding Gemm and putting
//! the normalisation constants into the graph is simplest when we emit the nodes ourselves; and
//! the prost types need no `protoc`. The graphs pass `onnx.checker.check_model(full_check=True)`
//! and match onnxruntime (`scripts/onnx_interop.py`, run by `scripts/check.sh`).

use std::sync::Arc;

use prost::Message as _;
use tract_onnx::pb;
use tract_onnx::prelude::*;

/// IR version 8 goes with opset 17 (ONNX 1.12+).
pub const IR_VERSION: i64 = 8;
pub const OPSET: i64 = 17;

/// Name of the symbolic batch dimension.
pub const BATCH_DIM: &str = "batch";

/// A dimension of a graph input/output.
#[derive(Debug, Clone, PartialEq)]
pub enum Dim {
    Batch,
    Fixed(i64),
}

/// A float32 graph input or output.
pub fn value_info(name: &str, dims: &[Dim], doc: &str) -> pb::ValueInfoProto {
    use pb::tensor_shape_proto::{Dimension, dimension::Value};
    pb::ValueInfoProto {
        name: name.into(),
        r#type: Some(pb::TypeProto {
            denotation: String::new(),
            value: Some(pb::type_proto::Value::TensorType(pb::type_proto::Tensor {
                elem_type: pb::tensor_proto::DataType::Float as i32,
                shape: Some(pb::TensorShapeProto {
                    dim: dims
                        .iter()
                        .map(|d| Dimension {
                            denotation: String::new(),
                            value: Some(match d {
                                Dim::Batch => Value::DimParam(BATCH_DIM.into()),
                                Dim::Fixed(n) => Value::DimValue(*n),
                            }),
                        })
                        .collect(),
                }),
            })),
        }),
        doc_string: doc.into(),
    }
}

/// The values of a float tensor (a trained weight), row-major.
pub fn tensor_values<const D: usize>(t: burn::prelude::Tensor<D>) -> anyhow::Result<Vec<f32>> {
    Ok(t.into_data()
        .as_slice::<f32>()
        .map_err(|e| anyhow::anyhow!("reading a weight tensor: {e:?}"))?
        .to_vec())
}

/// Weight (`[d_in, d_out]` row-major, burn's layout), bias (zeros if none), `d_in`, `d_out` of a
/// Dense layer.
pub fn linear_params(l: &burn::nn::Linear) -> anyhow::Result<(Vec<f32>, Vec<f32>, usize, usize)> {
    let [d_in, d_out] = l.weight.val().dims();
    let w = tensor_values(l.weight.val())?;
    let b = match &l.bias {
        Some(b) => tensor_values(b.val())?,
        None => vec![0.0; d_out],
    };
    Ok((w, b, d_in, d_out))
}

/// Builds a graph node by node; every helper returns the name of its output.
#[derive(Debug, Default)]
pub struct GraphBuilder {
    nodes: Vec<pb::NodeProto>,
    initializers: Vec<pb::TensorProto>,
    next: usize,
}

pub fn attr_int(name: &str, v: i64) -> pb::AttributeProto {
    pb::AttributeProto {
        name: name.into(),
        r#type: pb::attribute_proto::AttributeType::Int as i32,
        i: v,
        ..Default::default()
    }
}

/// An INTS attribute (axes of the Reduce ops that take them as attributes at opset 17).
pub fn attr_ints(name: &str, v: &[i64]) -> pb::AttributeProto {
    pb::AttributeProto {
        name: name.into(),
        r#type: pb::attribute_proto::AttributeType::Ints as i32,
        ints: v.to_vec(),
        ..Default::default()
    }
}

impl GraphBuilder {
    fn fresh(&mut self, prefix: &str) -> String {
        self.next += 1;
        format!("{prefix}_{}", self.next)
    }

    /// A float32 constant.
    pub fn constant_f32(&mut self, prefix: &str, dims: &[i64], data: &[f32]) -> String {
        debug_assert_eq!(dims.iter().product::<i64>() as usize, data.len());
        let name = self.fresh(prefix);
        self.initializers.push(pb::TensorProto {
            dims: dims.to_vec(),
            data_type: pb::tensor_proto::DataType::Float as i32,
            name: name.clone(),
            raw_data: data.iter().flat_map(|v| v.to_le_bytes()).collect(),
            ..Default::default()
        });
        name
    }

    /// An int64 constant (Slice bounds).
    pub fn constant_i64(&mut self, prefix: &str, data: &[i64]) -> String {
        let name = self.fresh(prefix);
        self.initializers.push(pb::TensorProto {
            dims: vec![data.len() as i64],
            data_type: pb::tensor_proto::DataType::Int64 as i32,
            name: name.clone(),
            raw_data: data.iter().flat_map(|v| v.to_le_bytes()).collect(),
            ..Default::default()
        });
        name
    }

    /// A node with one output.
    pub fn node(&mut self, op: &str, inputs: &[&str], attrs: Vec<pb::AttributeProto>) -> String {
        let out = self.fresh(&op.to_lowercase());
        self.node_into(op, inputs, attrs, &out);
        out
    }

    /// A node whose output has a given name (graph outputs).
    pub fn node_into(
        &mut self,
        op: &str,
        inputs: &[&str],
        attrs: Vec<pb::AttributeProto>,
        output: &str,
    ) {
        let name = self.fresh(&format!("{}_node", op.to_lowercase()));
        self.nodes.push(pb::NodeProto {
            input: inputs.iter().map(|s| s.to_string()).collect(),
            output: vec![output.into()],
            name,
            op_type: op.into(),
            ..Default::default()
        });
        if let Some(n) = self.nodes.last_mut() {
            n.attribute = attrs;
        }
    }

    /// `x·W + b` with `W` row-major `[d_in, d_out]` (burn's layout) and `b` of length `d_out`.
    pub fn dense(&mut self, x: &str, w: &[f32], b: &[f32], d_in: usize, d_out: usize) -> String {
        let w = self.constant_f32("w", &[d_in as i64, d_out as i64], w);
        let b = self.constant_f32("b", &[d_out as i64], b);
        self.node("Gemm", &[x, &w, &b], vec![])
    }

    /// A burn Dense layer as Gemm.
    pub fn linear(&mut self, x: &str, l: &burn::nn::Linear) -> anyhow::Result<String> {
        let (w, b, d_in, d_out) = linear_params(l)?;
        Ok(self.dense(x, &w, &b, d_in, d_out))
    }

    /// A burn Dense layer as MatMul + Add, for inputs of any rank (`[..., d_in]`; Gemm takes
    /// 2-D ones only).
    pub fn linear_any_rank(&mut self, x: &str, l: &burn::nn::Linear) -> anyhow::Result<String> {
        let (w, b, d_in, d_out) = linear_params(l)?;
        let w = self.constant_f32("w", &[d_in as i64, d_out as i64], &w);
        let b = self.constant_f32("b", &[d_out as i64], &b);
        let z = self.node("MatMul", &[x, &w], vec![]);
        Ok(self.add(&z, &b))
    }

    pub fn relu(&mut self, x: &str) -> String {
        self.node("Relu", &[x], vec![])
    }

    pub fn tanh(&mut self, x: &str) -> String {
        self.node("Tanh", &[x], vec![])
    }

    /// `min(max(x, lo), hi)` elementwise.
    pub fn clip(&mut self, x: &str, lo: f32, hi: f32) -> String {
        let lo = self.constant_f32("lo", &[], &[lo]);
        let hi = self.constant_f32("hi", &[], &[hi]);
        self.node("Clip", &[x, &lo, &hi], vec![])
    }

    /// `(x − offset)·scale` per column of a `[batch, n]` tensor (`offset`, `scale` of length n).
    pub fn affine_columns(&mut self, x: &str, offset: &[f32], scale: &[f32]) -> String {
        let n = offset.len() as i64;
        let o = self.constant_f32("offset", &[n], offset);
        let s = self.constant_f32("scale", &[n], scale);
        let d = self.node("Sub", &[x, &o], vec![]);
        self.node("Mul", &[&d, &s], vec![])
    }

    pub fn add(&mut self, a: &str, b: &str) -> String {
        self.node("Add", &[a, b], vec![])
    }

    /// `(x − offset)·scale` with scalar constants.
    pub fn affine_in(&mut self, x: &str, offset: f32, scale: f32) -> String {
        let o = self.constant_f32("offset", &[1], &[offset]);
        let s = self.constant_f32("scale", &[1], &[scale]);
        let d = self.node("Sub", &[x, &o], vec![]);
        self.node("Mul", &[&d, &s], vec![])
    }

    /// `x·scale + offset` with scalar constants.
    pub fn scale_shift(&mut self, x: &str, scale: f64, offset: f64) -> String {
        let s = self.constant_f32("scale", &[1], &[scale as f32]);
        let o = self.constant_f32("offset", &[1], &[offset as f32]);
        let m = self.node("Mul", &[x, &s], vec![]);
        self.node("Add", &[&m, &o], vec![])
    }

    /// `x·scale + offset` with scalar constants, into a named output.
    pub fn affine_out(&mut self, x: &str, scale: f32, offset: f32, output: &str) {
        let s = self.constant_f32("scale", &[1], &[scale]);
        let o = self.constant_f32("offset", &[1], &[offset]);
        let m = self.node("Mul", &[x, &s], vec![]);
        self.node_into("Add", &[&m, &o], vec![], output);
    }

    /// Columns `start..end` of a `[batch, n]` tensor.
    pub fn columns(&mut self, x: &str, start: i64, end: i64) -> String {
        let s = self.constant_i64("starts", &[start]);
        let e = self.constant_i64("ends", &[end]);
        let a = self.constant_i64("axes", &[1]);
        self.node("Slice", &[x, &s, &e, &a], vec![])
    }

    pub fn concat_columns(&mut self, parts: &[&str]) -> String {
        self.node("Concat", parts, vec![attr_int("axis", 1)])
    }

    /// The finished model, with `metadata` as `metadata_props`.
    pub fn finish(
        self,
        graph_name: &str,
        inputs: Vec<pb::ValueInfoProto>,
        outputs: Vec<pb::ValueInfoProto>,
        doc: &str,
        metadata: &[(&str, String)],
    ) -> pb::ModelProto {
        pb::ModelProto {
            ir_version: IR_VERSION,
            opset_import: vec![pb::OperatorSetIdProto {
                domain: String::new(),
                version: OPSET,
            }],
            producer_name: "ckmpilot-train".into(),
            producer_version: env!("CARGO_PKG_VERSION").into(),
            domain: "ckmpilot".into(),
            model_version: 1,
            doc_string: doc.into(),
            graph: Some(pb::GraphProto {
                node: self.nodes,
                name: graph_name.into(),
                initializer: self.initializers,
                input: inputs,
                output: outputs,
                ..Default::default()
            }),
            metadata_props: metadata
                .iter()
                .map(|(k, v)| pb::StringStringEntryProto {
                    key: (*k).into(),
                    value: v.clone(),
                })
                .collect(),
            ..Default::default()
        }
    }
}

/// Writes `<stem>.onnx` (`bytes`) and its card `<stem>.json` into `dir` (created if missing).
pub fn write_with_card(
    dir: &std::path::Path,
    stem: &str,
    bytes: &[u8],
    card: &impl serde::Serialize,
) -> anyhow::Result<(std::path::PathBuf, std::path::PathBuf)> {
    use anyhow::Context as _;
    anyhow::ensure!(!bytes.is_empty(), "empty ONNX encoding of {stem}");
    std::fs::create_dir_all(dir).with_context(|| format!("creating {}", dir.display()))?;
    let onnx = dir.join(format!("{stem}.onnx"));
    let json = dir.join(format!("{stem}.json"));
    std::fs::write(&onnx, bytes).with_context(|| format!("writing {}", onnx.display()))?;
    std::fs::write(&json, serde_json::to_string_pretty(card)?)
        .with_context(|| format!("writing {}", json.display()))?;
    Ok((onnx, json))
}

/// Serialised bytes of a model.
pub fn encode(model: &pb::ModelProto) -> Vec<u8> {
    model.encode_to_vec()
}

/// A model loaded into tract with every input's batch fixed to `batch` rows.
#[derive(Debug, Clone)]
pub struct TractRunner {
    plan: Arc<TypedRunnableModel>,
    input_cols: Vec<usize>,
    batch: usize,
}

impl TractRunner {
    /// `input_cols`: the column count of each `[batch, cols]` input, in order.
    pub fn new(bytes: &[u8], input_cols: &[usize], batch: usize) -> TractResult<Self> {
        let mut model = tract_onnx::onnx().model_for_read(&mut &bytes[..])?;
        for (i, &c) in input_cols.iter().enumerate() {
            model = model.with_input_fact(i, f32::fact([batch, c]).into())?;
        }
        let plan = model.into_optimized()?.into_runnable()?;
        Ok(TractRunner {
            plan,
            input_cols: input_cols.to_vec(),
            batch,
        })
    }

    /// Runs on row-major inputs of `batch` rows each; returns the first output, flattened.
    pub fn run(&self, inputs: &[&[f32]]) -> TractResult<Vec<f32>> {
        let tensors = inputs
            .iter()
            .zip(&self.input_cols)
            .map(|(data, &c)| Ok(Tensor::from_shape(&[self.batch, c], data)?.into()))
            .collect::<TractResult<TVec<TValue>>>()?;
        let out = self.plan.run(tensors)?;
        let first = out
            .first()
            .ok_or_else(|| TractError::msg("the model has no output"))?;
        Ok(first.try_as_plain_ram()?.as_slice::<f32>()?.to_vec())
    }
}
