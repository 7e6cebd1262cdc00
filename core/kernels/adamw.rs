//! AdamW with the global gradient-norm clip folded in, as one pass over each parameter split
//! across the cores.
//!
//! burn's `AdamW` is a dozen elementwise tensor ops per parameter, each a serial pass that
//! allocates its result on Flex, and the clip was two more (the squares' sum and the scaling).
//! Here every parameter's gradient is read once for the global norm, and the update reads
//! the parameter, its gradient and both moments and writes them back in one parallel pass.
//! The arithmetic is burn's (and PyTorch's) in f32, in burn's order:
//! m = b1 m + (1 - b1) g, v = b2 v + (1 - b2) g^2, p = (1 - lr wd) p - lr m^ / (sqrt(v^) + eps)
//! with m^ = m / (1 - b1^t) and v^ = v / (1 - b2^t), t counting the steps in which the
//! parameter had a gradient. The state is saved as safetensors (`optimizer.safetensors`).

use std::collections::HashMap;
use std::path::Path;

use anyhow::{Context, bail, ensure};
use burn::module::{Module, ModuleMapper, ModuleVisitor, Param, ParamId};
use burn::optim::GradientsParams;
use burn::tensor::{Tensor, TensorData};
use rayon::prelude::*;
use safetensors::{Dtype, SafeTensors, tensor::TensorView};

use crate::data::shard::{from_le_bytes, le_bytes};

/// Elements per parallel task: large enough that a task outweighs rayon's hand-off.
const CHUNK: usize = 1 << 14;
/// What a saved state says it is, in the safetensors metadata.
const FORMAT: &str = "groot-adamw-1";

/// AdamW's moments of every parameter that has had a gradient, and its hyper-parameters.
pub struct AdamW {
    beta_1: f32,
    beta_2: f32,
    epsilon: f32,
    weight_decay: f32,
    moments: HashMap<ParamId, Moments>,
}

/// One parameter's state.
#[derive(Clone, Debug, PartialEq)]
struct Moments {
    /// Steps taken with a gradient.
    time: i32,
    m: Vec<f32>,
    v: Vec<f32>,
}

impl AdamW {
    /// AdamW with PyTorch's betas (0.9, 0.999) and this epsilon and weight decay.
    pub fn new(epsilon: f32, weight_decay: f32) -> Self {
        Self {
            beta_1: 0.9,
            beta_2: 0.999,
            epsilon,
            weight_decay,
            moments: HashMap::new(),
        }
    }

    /// Scales the gradients together so that their global L2 norm is at most `clip` (as
    /// PyTorch's `clip_grad_norm_`), then takes one AdamW step at learning rate `lr`.
    /// Returns the updated model and the norm before clipping.
    pub fn step<M: Module>(
        &mut self,
        lr: f64,
        model: M,
        mut grads: GradientsParams,
        clip: f32,
    ) -> (M, f32) {
        let mut taken = TakeGrads {
            grads: &mut grads,
            out: HashMap::new(),
            squares: 0.0,
        };
        model.visit(&mut taken);
        let norm = taken.squares.sqrt() as f32;
        let factor = (norm > clip).then(|| clip / (norm + 1e-6));
        let mut update = Update {
            optim: self,
            grads: taken.out,
            lr,
            factor,
        };
        (model.map(&mut update), norm)
    }

    /// One parameter's update in place: `p`, its gradient `g` (scaled by `factor` first).
    fn update(&mut self, id: ParamId, p: &mut [f32], g: &[f32], lr: f64, factor: Option<f32>) {
        let state = self.moments.entry(id).or_insert_with(|| Moments {
            time: 0,
            m: vec![0.0; p.len()],
            v: vec![0.0; p.len()],
        });
        assert_eq!(
            state.m.len(),
            p.len(),
            "AdamW state of {id} has another size"
        );
        state.time += 1;
        let (b1, b2, eps) = (self.beta_1, self.beta_2, self.epsilon);
        let (c1, c2) = (1.0 - b1.powi(state.time), 1.0 - b2.powi(state.time));
        let decay = (1.0 - lr * self.weight_decay as f64) as f32;
        let lr = lr as f32;
        p.par_chunks_mut(CHUNK)
            .zip(g.par_chunks(CHUNK))
            .zip(state.m.par_chunks_mut(CHUNK))
            .zip(state.v.par_chunks_mut(CHUNK))
            .for_each(|(((p, g), m), v)| {
                let scale = factor.unwrap_or(1.0);
                for (((p, g), m), v) in p.iter_mut().zip(g).zip(m).zip(v) {
                    // Unclipped, g * 1 is g exactly.
                    let g = g * scale;
                    *m = *m * b1 + g * (1.0 - b1);
                    *v = *v * b2 + g * g * (1.0 - b2);
                    let delta = (*m / c1) / ((*v / c2).sqrt() + eps);
                    *p = *p * decay - delta * lr;
                }
            });
    }

    /// Writes the state to `path` as safetensors: `<id>.m` and `<id>.v` per parameter, the
    /// step counts in the metadata.
    pub fn save(&self, path: &Path) -> anyhow::Result<()> {
        let mut ids: Vec<&ParamId> = self.moments.keys().collect();
        ids.sort_by_key(|id| id.val());
        let bytes: Vec<(String, Vec<u8>, usize)> = ids
            .iter()
            .flat_map(|id| {
                let s = &self.moments[id];
                [("m", &s.m), ("v", &s.v)].map(|(k, x)| (format!("{id}.{k}"), le_bytes(x), x.len()))
            })
            .collect();
        let tensors = bytes
            .iter()
            .map(|(name, b, n)| Ok((name.clone(), TensorView::new(Dtype::F32, vec![*n], b)?)))
            .collect::<Result<Vec<_>, safetensors::SafeTensorError>>()?;
        let time: serde_json::Map<String, serde_json::Value> = ids
            .iter()
            .map(|id| (id.to_string(), self.moments[id].time.into()))
            .collect();
        let metadata = HashMap::from([
            ("format".to_string(), FORMAT.to_string()),
            (
                "time".to_string(),
                serde_json::Value::Object(time).to_string(),
            ),
        ]);
        safetensors::serialize_to_file(tensors, Some(metadata), path)
            .with_context(|| format!("{}: cannot write", path.display()))
    }

    /// Reads a state written by [`AdamW::save`] into this optimiser.
    pub fn load(&mut self, path: &Path) -> anyhow::Result<()> {
        let bytes =
            std::fs::read(path).with_context(|| format!("{}: cannot read", path.display()))?;
        let unreadable =
            |why: String| anyhow::anyhow!("{}: not an AdamW state: {why}", path.display());
        let (_, header) =
            SafeTensors::read_metadata(&bytes).map_err(|e| unreadable(e.to_string()))?;
        let meta = header.metadata().clone().unwrap_or_default();
        if meta.get("format").map(String::as_str) != Some(FORMAT) {
            return Err(unreadable(format!("its format is not {FORMAT}")));
        }
        let time: HashMap<String, i32> = serde_json::from_str(meta.get("time").map_or("", |s| s))
            .map_err(|e| unreadable(format!("step counts: {e}")))?;
        let tensors = SafeTensors::deserialize(&bytes).map_err(|e| unreadable(e.to_string()))?;
        let mut moments = HashMap::new();
        for (name, t) in time {
            let id: ParamId = name
                .parse()
                .map_err(|_| unreadable(format!("parameter id {name}")))?;
            let read = |k: &str| -> anyhow::Result<Vec<f32>> {
                let view = tensors
                    .tensor(&format!("{name}.{k}"))
                    .map_err(|e| unreadable(e.to_string()))?;
                ensure!(
                    view.dtype() == Dtype::F32,
                    unreadable(format!("{name}.{k} is not f32"))
                );
                Ok(from_le_bytes(view.data()))
            };
            let (m, v) = (read("m")?, read("v")?);
            if m.len() != v.len() || t < 1 {
                bail!(unreadable(format!(
                    "{name}: moments of {} and {}, step {t}",
                    m.len(),
                    v.len()
                )));
            }
            moments.insert(id, Moments { time: t, m, v });
        }
        self.moments = moments;
        Ok(())
    }
}

/// The sum of squares of `g`, in f32 per chunk and f64 across chunks, the same whatever
/// the threads (chunk sums are collected in order).
fn sum_squares(g: &[f32]) -> f64 {
    let parts: Vec<f64> = g
        .par_chunks(CHUNK)
        .map(|c| super::norm::dot8(c, c) as f64)
        .collect();
    parts.iter().sum()
}

/// Takes every parameter's gradient out of `grads` as f32 values, summing their squares in
/// the model's order (a map's order would change the norm's last bits from run to run).
struct TakeGrads<'a> {
    grads: &'a mut GradientsParams,
    out: HashMap<ParamId, Vec<f32>>,
    squares: f64,
}

impl ModuleVisitor for TakeGrads<'_> {
    fn visit_float<const D: usize>(&mut self, param: &Param<Tensor<D>>) {
        if let Some(g) = self.grads.remove::<D>(param.id) {
            let values = g.into_data().try_into_vec::<f32>().expect("f32 gradients");
            self.squares += sum_squares(&values);
            self.out.insert(param.id, values);
        }
    }
}

/// Replaces each parameter that has a gradient by its AdamW update.
struct Update<'a> {
    optim: &'a mut AdamW,
    grads: HashMap<ParamId, Vec<f32>>,
    lr: f64,
    factor: Option<f32>,
}

impl ModuleMapper for Update<'_> {
    fn map_float<const D: usize>(&mut self, param: Param<Tensor<D>>) -> Param<Tensor<D>> {
        let (id, tensor, mapper) = param.consume();
        let Some(grad) = self.grads.remove(&id) else {
            return Param::from_mapped_value(id, tensor, mapper);
        };
        let require_grad = tensor.is_require_grad();
        let inner = tensor.inner();
        let (device, shape) = (inner.device(), inner.shape());
        let mut values = inner
            .into_data()
            .try_into_vec::<f32>()
            .expect("f32 parameters");
        self.optim
            .update(id, &mut values, &grad, self.lr, self.factor);
        let data = TensorData::new(values, shape);
        let mut updated = Tensor::from_inner(Tensor::from_data(data, &device));
        if require_grad {
            updated = updated.require_grad();
        }
        Param::from_mapped_value(id, updated, mapper)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::model::{Config, Groot};
    use burn::optim::AdamWConfig;
    use burn::tensor::Device;

    fn config() -> Config {
        Config::parse(include_str!("../../assets/configs/tiny.toml")).unwrap()
    }

    fn model(config: &Config) -> Groot {
        let device = Device::flex().autodiff();
        device.seed(3);
        Groot::init(&config.model, 40, &device)
    }

    /// A loss whose gradient differs in every element: the sum over parameters of p sin(3p).
    fn grads(model: &Groot) -> GradientsParams {
        struct Loss(Option<Tensor<1>>);
        impl ModuleVisitor for Loss {
            fn visit_float<const D: usize>(&mut self, param: &Param<Tensor<D>>) {
                let p = param.val();
                let term = (p.clone() * p.mul_scalar(3.0).sin()).sum();
                self.0 = Some(self.0.take().map_or(term.clone(), |l| l + term));
            }
        }
        let mut loss = Loss(None);
        model.visit(&mut loss);
        GradientsParams::from_grads(loss.0.unwrap().backward(), model)
    }

    fn values(model: &Groot) -> Vec<f32> {
        struct All(Vec<f32>);
        impl ModuleVisitor for All {
            fn visit_float<const D: usize>(&mut self, param: &Param<Tensor<D>>) {
                self.0
                    .extend(param.val().into_data().try_into_vec::<f32>().unwrap());
            }
        }
        let mut all = All(Vec::new());
        model.visit(&mut all);
        all.0
    }

    /// What the training loop did before: the global clip as burn tensor ops, then burn's
    /// AdamW through its ModuleOptimizer.
    fn burn_step(
        optim: &mut burn::optim::ModuleOptimizer,
        lr: f64,
        model: Groot,
        mut grads: GradientsParams,
        clip: f32,
    ) -> (Groot, f32) {
        struct Norm<'a>(&'a GradientsParams, f64);
        impl ModuleVisitor for Norm<'_> {
            fn visit_float<const D: usize>(&mut self, param: &Param<Tensor<D>>) {
                if let Some(g) = self.0.get::<D>(param.id) {
                    self.1 += g.square().sum().into_scalar::<f32>() as f64;
                }
            }
        }
        struct Scale<'a>(&'a mut GradientsParams, f32);
        impl ModuleVisitor for Scale<'_> {
            fn visit_float<const D: usize>(&mut self, param: &Param<Tensor<D>>) {
                if let Some(g) = self.0.remove::<D>(param.id) {
                    self.0.register(param.id, g.mul_scalar(self.1));
                }
            }
        }
        let mut norm = Norm(&grads, 0.0);
        model.visit(&mut norm);
        let norm = norm.1.sqrt() as f32;
        if norm > clip {
            model.visit(&mut Scale(&mut grads, clip / (norm + 1e-6)));
        }
        (optim.step(lr, model, grads), norm)
    }

    #[test]
    fn it_takes_burn_adamw_steps_after_the_global_norm_clip() {
        let config = config();
        for clip in [0.5, f32::INFINITY] {
            let mut burn_optim = AdamWConfig::new()
                .with_beta_1(0.9)
                .with_beta_2(0.999)
                .with_epsilon(config.train.epsilon)
                .with_weight_decay(0.1)
                .init();
            let mut train = config.train.clone();
            train.weight_decay = 0.1;
            let mut ours = train.optimizer();
            let start = model(&config);
            let (mut a, mut b) = (start.clone(), start.clone());
            for step in 0..4 {
                let lr = 1e-2 / (step + 1) as f64;
                let (grads_a, grads_b) = (grads(&a), grads(&b));
                let (next, norm_a) = burn_step(&mut burn_optim, lr, a, grads_a, clip);
                a = next;
                let (next, norm_b) = ours.step(lr, b, grads_b, clip);
                b = next;
                assert!(norm_a > 1.0, "the clip at 0.5 must act: norm {norm_a}");
                assert!(
                    (norm_a - norm_b).abs() <= 1e-5 * norm_a,
                    "{norm_a} {norm_b}"
                );
            }
            let (va, vb) = (values(&a), values(&b));
            let worst = va
                .iter()
                .zip(&vb)
                .map(|(x, y)| (x - y).abs())
                .fold(0.0, f32::max);
            assert!(worst < 1e-6, "clip {clip}: parameters differ by {worst}");
            let moved = values(&start)
                .iter()
                .zip(&va)
                .map(|(x, y)| (x - y).abs())
                .fold(0.0, f32::max);
            assert!(moved > 1e-3, "four steps moved the parameters by {moved}");
        }
    }

    #[test]
    fn a_saved_state_resumes_the_same_steps() {
        let config = config();
        let tmp = tempfile::tempdir().unwrap();
        let path = tmp.path().join("optimizer.safetensors");
        let mut first = config.train.optimizer();
        let start = model(&config);
        let g = grads(&start);
        let (model, _) = first.step(1e-2, start, g, 1.0);
        first.save(&path).unwrap();
        let mut second = config.train.optimizer();
        second.load(&path).unwrap();
        assert_eq!(second.moments, first.moments);
        let (a, _) = first.step(1e-2, model.clone(), grads(&model), 1.0);
        let (b, _) = second.step(1e-2, model.clone(), grads(&model), 1.0);
        assert_ne!(values(&a), values(&model), "the step moved the parameters");
        assert_eq!(values(&a), values(&b));
    }

    #[test]
    fn a_file_that_is_not_a_state_is_an_error_naming_it() {
        let config = config();
        let tmp = tempfile::tempdir().unwrap();
        let path = tmp.path().join("weights.safetensors");
        crate::model::weights::save_weights(&model(&config), &path, false).unwrap();
        let err = config
            .train
            .optimizer()
            .load(&path)
            .unwrap_err()
            .to_string();
        assert!(
            err.contains("weights.safetensors") && err.contains("not an AdamW state"),
            "{err}"
        );
        std::fs::write(&path, b"not safetensors").unwrap();
        let err = config
            .train
            .optimizer()
            .load(&path)
            .unwrap_err()
            .to_string();
        assert!(err.contains("weights.safetensors"), "{err}");
    }
}
