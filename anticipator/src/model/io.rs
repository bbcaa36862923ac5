//! Model files: `NAME.safetensors` holds the weights (f32, one tensor per
//! layer and ensemble member: `m0.lstm.w_x`, ...); `NAME.json`, the card,
//! says what they are: feature layout, normalisation, threshold, seed,
//! training, metrics and data provenance, and the SHA-256 of the weights
//! file, so a card never vouches for other weights.
//!
//! Loading refuses, with an error that says why: a missing card, a card of
//! another format version, weights whose hash or tensors do not match the
//! card.

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

use safetensors::tensor::{Dtype, SafeTensors, TensorView};
use serde::{Deserialize, Serialize};
use sha2::{Digest, Sha256};

use super::{Model, ModelError, ModelKind, Net, Normalisation, Shape};
use crate::atomic_file::{write_atomically, AtomicWriteError};
use crate::episode::Maneuver;
use crate::features::FeatureLayout;
use crate::setting::Setting;

/// The `format` of every card.
pub const CARD_FORMAT: &str = "b4c-model";
/// Bumped whenever the card or the tensor layout changes meaning.
pub const CARD_FORMAT_VERSION: u32 = 1;
/// The one metadata key of the safetensors header.
const ST_FORMAT_KEY: &str = "format";

/// How the weights were obtained.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct TrainingRecord {
    pub optimizer: String,
    pub learning_rate: f64,
    pub weight_decay: f64,
    pub epochs: usize,
    /// The epoch whose weights these are.
    pub selected_epoch: usize,
    /// How epoch and threshold were chosen (`validation`, `reference`, or
    /// `last-epoch`).
    pub selection: String,
    pub loss: String,
    pub train_sequences: usize,
    pub validation_events: usize,
    /// Gradient chunks (fixed, so results do not depend on the threads).
    pub chunks: usize,
}

/// Where the training data came from.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Provenance {
    /// e.g. `brain4cars folds/all_new_features/fold_1`.
    pub data: String,
    /// Data files read, with their SHA-256.
    pub files: BTreeMap<String, String>,
    /// The command that wrote the model.
    pub command: String,
    pub b4c_version: String,
    pub license: String,
}

/// The JSON sidecar of a weights file.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct ModelCard {
    pub format: String,
    pub format_version: u32,
    pub name: String,
    pub kind: ModelKind,
    pub setting: Setting,
    pub feature_layout: FeatureLayout,
    /// Outputs 1..=K; output 0 is the padding label.
    pub classes: Vec<Maneuver>,
    pub shape: Shape,
    pub members: usize,
    pub param_count: usize,
    /// Applied to every feature vector before the network; `None`: raw.
    pub normalisation: Option<Normalisation>,
    /// Maneuver probability below which a step counts as end_action.
    pub threshold: f32,
    pub seed: u64,
    pub training: TrainingRecord,
    /// Scores measured when the model was made (macro Pr/Re/F1, TTM, fpp
    /// on the named selection set), keyed `<set>.<metric>`.
    pub metrics: BTreeMap<String, f64>,
    pub provenance: Provenance,
    /// SHA-256 of the safetensors file, hex.
    pub weights_sha256: String,
}

/// The card beside a weights file: `x.safetensors` -> `x.json`.
pub fn card_path(weights: &Path) -> PathBuf {
    weights.with_extension("json")
}

/// The shipped anticipator: `anticipator/models/f-rnn-el.safetensors` of
/// this source tree. (The CLI lets `$B4C_MODEL` stand in for it; the
/// library reads no environment.)
pub fn shipped_model_path() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("models/f-rnn-el.safetensors")
}

fn hex(bytes: &[u8]) -> String {
    bytes.iter().map(|b| format!("{b:02x}")).collect()
}

pub fn sha256_hex(bytes: &[u8]) -> String {
    hex(&Sha256::digest(bytes))
}

fn io_err(path: &Path) -> impl FnOnce(std::io::Error) -> ModelError + '_ {
    move |source| ModelError::Io { path: path.display().to_string(), source }
}

/// The weights of a model as safetensors bytes.
pub fn weights_bytes(model: &Model) -> Result<Vec<u8>, ModelError> {
    let shape = model.card.shape;
    let mut owned: Vec<(String, Vec<usize>, Vec<u8>)> = Vec::new();
    for (k, net) in model.members.iter().enumerate() {
        for t in shape.tensors() {
            let data: Vec<u8> = net.params()[t.range()].iter().flat_map(|v| v.to_le_bytes()).collect();
            let dims = if t.rows == 1 { vec![t.cols] } else { vec![t.rows, t.cols] };
            owned.push((format!("m{k}.{}", t.name), dims, data));
        }
    }
    let views = owned
        .iter()
        .map(|(name, dims, data)| TensorView::new(Dtype::F32, dims.clone(), data).map(|v| (name.clone(), v)))
        .collect::<Result<Vec<_>, _>>()
        .map_err(|source| ModelError::Safetensors { path: "<memory>".into(), source })?;
    let meta = std::collections::HashMap::from([(
        ST_FORMAT_KEY.to_string(),
        format!("{CARD_FORMAT}/{CARD_FORMAT_VERSION}"),
    )]);
    safetensors::tensor::serialize(views, Some(meta))
        .map_err(|source| ModelError::Safetensors { path: "<memory>".into(), source })
}

/// Writes `path` (safetensors) and its card, each whole or not at all;
/// fills the card's hash.
pub fn save(model: &mut Model, path: &Path) -> Result<(), ModelError> {
    let bytes = weights_bytes(model)?;
    model.card.weights_sha256 = sha256_hex(&bytes);
    model.card.param_count = model.card.shape.param_count() * model.members.len();
    model.card.members = model.members.len();
    let card = serde_json::to_string_pretty(&model.card)
        .map_err(|e| ModelError::BadCard { path: path.display().to_string(), problem: e.to_string() })?;
    if let Some(dir) = path.parent().filter(|d| !d.as_os_str().is_empty()) {
        std::fs::create_dir_all(dir).map_err(io_err(dir))?;
    }
    let atomic_err = |e: AtomicWriteError| ModelError::Io { path: e.path.display().to_string(), source: e.source };
    write_atomically(path, &bytes).map_err(atomic_err)?;
    write_atomically(&card_path(path), (card + "\n").as_bytes()).map_err(atomic_err)
}

/// Reads a model and its card, checking that they belong together.
pub fn load(path: &Path) -> Result<Model, ModelError> {
    let shown = path.display().to_string();
    let bytes = std::fs::read(path).map_err(io_err(path))?;
    let cp = card_path(path);
    let card_text = match std::fs::read_to_string(&cp) {
        Ok(t) => t,
        Err(e) if e.kind() == std::io::ErrorKind::NotFound => {
            return Err(ModelError::MissingCard { path: shown, expected: cp.display().to_string() })
        }
        Err(e) => return Err(io_err(&cp)(e)),
    };
    from_parts(&shown, &cp.display().to_string(), &card_text, &bytes)
}

/// Builds a model from a card's text and the bytes of its weights file, as
/// [`load`] does once both are read; `weights_name` and `card_name` name
/// them in errors. Separate from the file reading so the fuzz targets and
/// the corpus replay test reach the card and safetensors parsers directly.
pub fn from_parts(weights_name: &str, card_name: &str, card_text: &str, bytes: &[u8]) -> Result<Model, ModelError> {
    let shown = weights_name.to_string();
    let card = parse_card(card_text).map_err(|problem| ModelError::BadCard { path: card_name.to_string(), problem })?;
    let hash = sha256_hex(bytes);
    if hash != card.weights_sha256 {
        return Err(ModelError::Mismatch {
            path: shown,
            problem: format!(
                "SHA-256 {hash} but the card {card_name} names {} (weights and card from different runs?)",
                card.weights_sha256
            ),
        });
    }
    let members = read_members(bytes, &card).map_err(|problem| ModelError::Mismatch { path: shown.clone(), problem })?;
    Model::new(card, members)
}

/// Parses and checks a card on its own.
pub fn parse_card(text: &str) -> Result<ModelCard, String> {
    // Read format and version first, so a card of another version says so
    // instead of failing on whichever field changed.
    let head: serde_json::Value = serde_json::from_str(text).map_err(|e| format!("not JSON: {e}"))?;
    let format = head.get("format").and_then(|v| v.as_str()).unwrap_or("");
    if format != CARD_FORMAT {
        return Err(format!("format {format:?}, expected {CARD_FORMAT:?}"));
    }
    let version = head.get("format_version").and_then(|v| v.as_u64());
    if version != Some(u64::from(CARD_FORMAT_VERSION)) {
        return Err(format!(
            "format version {version:?}; this b4c reads version {CARD_FORMAT_VERSION} (retrain or use the matching b4c)"
        ));
    }
    let card: ModelCard = serde_json::from_value(head).map_err(|e| format!("bad card: {e}"))?;
    card.shape.check()?;
    if card.shape.input_dims != card.feature_layout.dims() {
        return Err(format!(
            "shape takes {} inputs but the layout {} has {}",
            card.shape.input_dims,
            card.feature_layout.name(),
            card.feature_layout.dims()
        ));
    }
    if card.shape.outputs != card.setting.output_count() || card.classes != card.setting.classes() {
        return Err(format!("outputs/classes do not fit the setting {}", card.setting));
    }
    if let Some(n) = &card.normalisation {
        if n.mean.len() != card.shape.input_dims || n.std.len() != card.shape.input_dims {
            return Err("normalisation does not have one mean and std per input".into());
        }
        if n.std.iter().any(|s| !(s.is_finite() && *s > 0.0)) || n.mean.iter().any(|m| !m.is_finite()) {
            return Err("normalisation holds a non-finite mean or a non-positive std".into());
        }
    }
    if !card.threshold.is_finite() || card.members == 0 {
        return Err("threshold not finite or no members".into());
    }
    Ok(card)
}

fn read_members(bytes: &[u8], card: &ModelCard) -> Result<Vec<Net>, String> {
    let st = SafeTensors::deserialize(bytes).map_err(|e| format!("not a safetensors file: {e}"))?;
    let specs = card.shape.tensors();
    // `members` comes from the card: a count past usize is simply wrong.
    let expected = specs.len().checked_mul(card.members);
    if expected != Some(st.len()) {
        return Err(format!("{} tensors, the card's shape needs {} x {} members", st.len(), specs.len(), card.members));
    }
    (0..card.members)
        .map(|k| {
            // Every tensor is checked against the card before the weights
            // are allocated, so the card's shape cannot ask for more memory
            // than the file holds.
            let mut views = Vec::with_capacity(specs.len());
            for t in &specs {
                let name = format!("m{k}.{}", t.name);
                let view = st.tensor(&name).map_err(|_| format!("tensor {name} missing"))?;
                let dims = if t.rows == 1 { vec![t.cols] } else { vec![t.rows, t.cols] };
                if view.dtype() != Dtype::F32 || view.shape() != dims.as_slice() {
                    return Err(format!(
                        "tensor {name} is {:?} {:?}, expected F32 {dims:?} (features or setting of another model?)",
                        view.dtype(),
                        view.shape()
                    ));
                }
                views.push(view);
            }
            let mut params = vec![0.0f32; card.shape.param_count()];
            for (t, view) in specs.iter().zip(&views) {
                for (v, chunk) in params[t.range()].iter_mut().zip(view.data().chunks_exact(4)) {
                    *v = f32::from_le_bytes([chunk[0], chunk[1], chunk[2], chunk[3]]);
                }
            }
            if let Some(i) = params.iter().position(|v| !v.is_finite()) {
                return Err(format!("member {k}: weight {i} is not finite"));
            }
            Net::from_params(card.shape, params).ok_or_else(|| "parameter count".to_string())
        })
        .collect()
}

/// A blank card for a freshly trained model (the trainer fills the rest).
pub fn new_card(kind: ModelKind, setting: Setting, shape: Shape, seed: u64) -> ModelCard {
    ModelCard {
        format: CARD_FORMAT.into(),
        format_version: CARD_FORMAT_VERSION,
        name: kind.name().into(),
        kind,
        setting,
        feature_layout: setting.feature_layout(),
        classes: setting.classes().to_vec(),
        shape,
        members: 1,
        param_count: shape.param_count(),
        normalisation: None,
        threshold: 0.5,
        seed,
        training: TrainingRecord {
            optimizer: String::new(),
            learning_rate: 0.0,
            weight_decay: 0.0,
            epochs: 0,
            selected_epoch: 0,
            selection: String::new(),
            loss: String::new(),
            train_sequences: 0,
            validation_events: 0,
            chunks: 0,
        },
        metrics: BTreeMap::new(),
        provenance: Provenance {
            data: String::new(),
            files: BTreeMap::new(),
            command: String::new(),
            b4c_version: env!("CARGO_PKG_VERSION").into(),
            license: "Brain4Cars data: free for educational and non-commercial use; cite Jain et al., ICCV 2015".into(),
        },
        weights_sha256: String::new(),
    }
}
