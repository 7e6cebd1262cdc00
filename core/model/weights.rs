//! A model's weights on disk: safetensors (readable from Python), written in f32 or f16 and
//! checked against the config before they are loaded; parameter ids derived from module
//! paths, so that optimiser state matches across processes. The run directory that holds
//! them is `crate::run`'s.

use std::path::Path;

use anyhow::{Context, bail};
use burn::module::{Module, ModuleMapper, Param, ParamId};
use burn::store::{FloatCastAdapter, ModuleSnapshot, SafetensorsStore};
use burn::tensor::{DType, Device, Tensor};

use super::Groot;
use super::config::one_line;

impl Groot {
    /// A new model whose parameter ids are derived from their paths, so that optimiser
    /// state (keyed by id) matches the same parameter in another process.
    pub fn init(config: &super::ModelConfig, vocab: usize, device: &Device) -> Self {
        Groot::new(config, vocab, device).map(&mut StableIds::default())
    }
}

/// Writes the weights as safetensors, in f16 when `half`.
pub fn save_weights(model: &Groot, path: &Path, half: bool) -> anyhow::Result<()> {
    let mut store = SafetensorsStore::from_file(path).metadata("format", "groot-weights");
    if half {
        store = store.with_to_adapter(FloatCastAdapter::to(DType::F16));
    }
    model
        .save_into(&mut store)
        .map_err(|e| anyhow::anyhow!("{}: cannot write weights: {e}", path.display()))
}

/// The most bytes a safetensors header may take.
const MAX_HEADER: u64 = 16 << 20;

/// The number of values a safetensors file holds, from its header alone.
pub fn stored_params(path: &Path) -> anyhow::Result<u128> {
    use std::io::Read;
    let unreadable = |why: &str| anyhow::anyhow!("{}: unreadable weights: {why}", path.display());
    let mut file =
        std::fs::File::open(path).with_context(|| format!("{}: cannot open", path.display()))?;
    let size = file.metadata()?.len();
    let mut len = [0u8; 8];
    file.read_exact(&mut len)
        .map_err(|_| unreadable("shorter than its header"))?;
    let len = u64::from_le_bytes(len);
    if len > MAX_HEADER || len + 8 > size {
        return Err(unreadable(&format!("a header of {len} bytes")));
    }
    let mut header = vec![0u8; len as usize];
    file.read_exact(&mut header)
        .map_err(|_| unreadable("truncated header"))?;
    let header: serde_json::Value =
        serde_json::from_slice(&header).map_err(|_| unreadable("malformed header"))?;
    let tensors = header
        .as_object()
        .ok_or_else(|| unreadable("malformed header"))?;
    let mut total: u128 = 0;
    for (name, tensor) in tensors.iter().filter(|(k, _)| *k != "__metadata__") {
        let shape = tensor["shape"]
            .as_array()
            .ok_or_else(|| unreadable(&format!("tensor {name} has no shape")))?;
        let mut count: u128 = 1;
        for dim in shape {
            let dim = dim
                .as_u64()
                .ok_or_else(|| unreadable(&format!("tensor {name} has a bad shape")))?;
            count = count.saturating_mul(u128::from(dim));
        }
        total = total.saturating_add(count);
    }
    Ok(total)
}

/// Loads safetensors weights into `model`, failing on any tensor that is missing, extra or
/// of the wrong shape (a config that disagrees with the weights).
pub fn load_weights(mut model: Groot, path: &Path) -> anyhow::Result<Groot> {
    if !path.is_file() {
        bail!("{}: missing weights file", path.display());
    }
    let mut store =
        SafetensorsStore::from_file(path).with_from_adapter(FloatCastAdapter::to(DType::F32));
    let result = model.load_from(&mut store).map_err(|e| {
        let message = e.to_string();
        match first_mismatch(&message) {
            Some(m) => anyhow::anyhow!("{}: weights disagree with the config: {m}", path.display()),
            None => anyhow::anyhow!(
                "{}: unreadable weights: {}",
                path.display(),
                one_line(&message)
            ),
        }
    })?;
    if let Some(e) = result.errors.first() {
        bail!(
            "{}: weights disagree with the config: {}",
            path.display(),
            one_line(&format!("{e:?}"))
        );
    }
    if let Some((name, _)) = result.missing.first() {
        bail!(
            "{}: weights disagree with the config: tensor {name} is missing",
            path.display()
        );
    }
    if let Some(name) = result.unused.first() {
        bail!(
            "{}: weights disagree with the config: unexpected tensor {name}",
            path.display()
        );
    }
    Ok(model)
}

/// Assigns each parameter an id hashed from its module path.
#[derive(Default)]
struct StableIds {
    path: Vec<String>,
}

impl ModuleMapper for StableIds {
    fn enter_module(&mut self, name: &str, _container_type: &str) {
        self.path.push(name.to_string());
    }

    fn exit_module(&mut self, _name: &str, _container_type: &str) {
        self.path.pop();
    }

    fn map_float<const D: usize>(&mut self, param: Param<Tensor<D>>) -> Param<Tensor<D>> {
        let (_, value, mapper) = param.consume();
        let id = crate::seed::mix(fnv1a(&self.path.join(".")));
        Param::from_mapped_value(ParamId::from(id), value, mapper)
    }
}

fn fnv1a(text: &str) -> u64 {
    text.bytes().fold(0xcbf2_9ce4_8422_2325, |h, b| {
        (h ^ b as u64).wrapping_mul(0x0100_0000_01b3)
    })
}

/// "tensor P is [..] in the file, the config makes [..] (and N more)" from a store error.
fn first_mismatch(message: &str) -> Option<String> {
    let count = message.matches("ShapeMismatch").count();
    let at = message.find("ShapeMismatch")?;
    let rest = &message[at..];
    let path = rest.split('"').nth(1)?;
    let dims = |key: &str| -> Option<String> {
        let i = rest.find(key)?;
        let open = rest[i..].find('[')? + i;
        let close = rest[open..].find(']')? + open;
        Some(rest[open..=close].to_string())
    };
    let more = if count > 1 {
        format!(" (and {} more)", count - 1)
    } else {
        String::new()
    };
    Some(format!(
        "tensor {path} is {} in the file, the config makes {}{more}",
        dims("found")?,
        dims("expected")?
    ))
}
