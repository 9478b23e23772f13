//! Checkpoints as safetensors files: named parameter tensors plus a JSON metadata header
//! (architecture, normalizers, config, version), so Python tools can open them too. safetensors
//! has no checksum, so the header also carries an xxh3 hash of every tensor's bytes and of the
//! other metadata (`checksums`), checked on load: a flipped bit is an error naming the file and
//! the first tensor (or `metadata`) that differs, not a model that silently plans badly. A file
//! without its checksum table does not load.

use std::collections::{BTreeMap, HashMap};
use std::path::{Path, PathBuf};

use safetensors::tensor::TensorView;
use safetensors::SafeTensors;
use serde::de::DeserializeOwned;
use serde::Serialize;

use crate::nn::Params;
use crate::optim::Adam;
use crate::tensor::{Shape, Tensor};
use crate::Float;

/// What can go wrong reading or writing a checkpoint; every message names the file and, where
/// it applies, the tensor or metadata key.
#[derive(Debug, thiserror::Error)]
pub enum CheckpointError {
    #[error("checkpoint {path}: {source}")]
    Io { path: PathBuf, source: std::io::Error },
    #[error("checkpoint {path}: not a readable safetensors file ({message})")]
    Format { path: PathBuf, message: String },
    #[error("checkpoint {path}: tensor `{name}` is missing")]
    Missing { path: PathBuf, name: String },
    #[error("checkpoint {path}: tensor `{name}` has shape {found:?}, the model needs {expected:?}")]
    Shape {
        path: PathBuf,
        name: String,
        expected: Vec<usize>,
        found: Vec<usize>,
    },
    #[error("checkpoint {path}: tensor `{name}` is {found}, expected {expected}")]
    Dtype {
        path: PathBuf,
        name: String,
        expected: String,
        found: String,
    },
    #[error("checkpoint {path}: tensor `{name}` is not part of this model")]
    Unexpected { path: PathBuf, name: String },
    #[error("checkpoint {path}: metadata `{key}`: {message}")]
    Metadata {
        path: PathBuf,
        key: String,
        message: String,
    },
    #[error("checkpoint {path}: {what} does not match its checksum: the file is corrupt (restore or recreate it)")]
    Corrupt { path: PathBuf, what: String },
}

/// The metadata key of the checksums: `{"tensors": {name: hex}, "metadata": hex}`.
const CHECKSUMS: &str = "checksums";
/// A second key saying the file has checksums (and covered by them), so that a lost table is
/// named as such.
const INTEGRITY: (&str, &str) = ("integrity", "xxh3");

fn xxh3(bytes: &[u8]) -> String {
    format!("{:016x}", xxhash_rust::xxh3::xxh3_64(bytes))
}

/// The hash of the header's other entries, as stored (strings), in key order.
fn metadata_hash<'a>(entries: impl Iterator<Item = (&'a String, &'a String)>) -> String {
    let mut sorted: Vec<_> = entries.filter(|(k, _)| k.as_str() != CHECKSUMS).collect();
    sorted.sort();
    let mut text = String::new();
    for (k, v) in sorted {
        text += &format!("{}:{k}={v}\n", k.len());
    }
    xxh3(text.as_bytes())
}

/// Named tensors and JSON metadata values.
#[derive(Clone, Debug)]
pub struct Checkpoint<T: Float> {
    pub tensors: Vec<(String, Tensor<T>)>,
    pub metadata: BTreeMap<String, serde_json::Value>,
    /// Where it was loaded from (for error messages); empty for a new one.
    pub path: PathBuf,
}

impl<T: Float> Checkpoint<T> {
    /// A checkpoint of `params`, stamped with the format and the crate version.
    pub fn new(params: &Params<T>) -> Self {
        let tensors = params.names.iter().cloned().zip(params.values()).collect();
        let mut metadata = BTreeMap::new();
        metadata.insert("format".into(), "limber".into());
        metadata.insert("version".into(), env!("CARGO_PKG_VERSION").into());
        Self {
            tensors,
            metadata,
            path: PathBuf::new(),
        }
    }

    /// Adds a metadata entry (architecture, normalizer, config, ...).
    pub fn with_meta(mut self, key: &str, value: &impl Serialize) -> Self {
        self.metadata.insert(
            key.into(),
            serde_json::to_value(value).expect("metadata serializes to JSON"),
        );
        self
    }

    /// Adds further named tensors (optimizer state, normalizer statistics, ...).
    pub fn with_tensors(mut self, tensors: impl IntoIterator<Item = (String, Tensor<T>)>) -> Self {
        self.tensors.extend(tensors);
        self
    }

    /// A metadata entry, parsed.
    pub fn meta<V: DeserializeOwned>(&self, key: &str) -> Result<V, CheckpointError> {
        let value = self
            .metadata
            .get(key)
            .ok_or_else(|| self.meta_error(key, "missing".into()))?;
        serde_json::from_value(value.clone()).map_err(|e| self.meta_error(key, e.to_string()))
    }

    fn meta_error(&self, key: &str, message: String) -> CheckpointError {
        CheckpointError::Metadata {
            path: self.path.clone(),
            key: key.into(),
            message,
        }
    }

    /// Adds Adam's step count (`{prefix}_t`) and moments (`{prefix}/m/{name}`, `{prefix}/v/{name}`,
    /// none before its first step) for `params`, so that a resumed run continues the same steps.
    pub fn with_adam(self, prefix: &str, adam: &Adam<T>, params: &Params<T>) -> Self {
        let moments: Vec<(String, Tensor<T>)> = params
            .names
            .iter()
            .zip(&params.vars)
            .zip(adam.m.iter().zip(&adam.v))
            .flat_map(|((n, p), (m, v))| {
                [
                    (format!("{prefix}/m/{n}"), Tensor::from_vec(m.clone(), p.shape())),
                    (format!("{prefix}/v/{n}"), Tensor::from_vec(v.clone(), p.shape())),
                ]
            })
            .collect();
        self.with_tensors(moments).with_meta(&format!("{prefix}_t"), &adam.t)
    }

    /// The Adam state [`Checkpoint::with_adam`] stored for `params`, with learning rate `lr`.
    pub fn adam(&self, prefix: &str, lr: T, params: &Params<T>) -> Result<Adam<T>, CheckpointError> {
        let mut adam = Adam::new(lr);
        adam.t = self.meta(&format!("{prefix}_t"))?;
        if adam.t > 0 {
            for (name, p) in params.names.iter().zip(&params.vars) {
                for (which, into) in [("m", &mut adam.m), ("v", &mut adam.v)] {
                    let key = format!("{prefix}/{which}/{name}");
                    let t = self.tensor(&key).ok_or_else(|| CheckpointError::Missing {
                        path: self.path.clone(),
                        name: key.clone(),
                    })?;
                    if t.shape() != p.shape() {
                        return Err(CheckpointError::Shape {
                            path: self.path.clone(),
                            name: key,
                            expected: vec![p.shape().0, p.shape().1],
                            found: vec![t.shape().0, t.shape().1],
                        });
                    }
                    into.push(t.to_vec());
                }
            }
        }
        Ok(adam)
    }

    pub fn tensor(&self, name: &str) -> Option<&Tensor<T>> {
        self.tensors.iter().find(|(n, _)| n == name).map(|(_, t)| t)
    }

    /// The parameters a model with these names and shapes needs, in its order. Any missing,
    /// misshapen or extra tensor under `prefix` is an error that names it.
    pub fn params(&self, expected: &[(String, Shape)], prefix: &str) -> Result<Params<T>, CheckpointError> {
        let path = || self.path.clone();
        if let Some((name, _)) = self
            .tensors
            .iter()
            .find(|(n, _)| n.starts_with(prefix) && !expected.iter().any(|(e, _)| *e == n[prefix.len()..]))
        {
            return Err(CheckpointError::Unexpected {
                path: path(),
                name: name.clone(),
            });
        }
        let mut named = Vec::with_capacity(expected.len());
        for (name, shape) in expected {
            let full = format!("{prefix}{name}");
            let t = self.tensor(&full).ok_or_else(|| CheckpointError::Missing {
                path: path(),
                name: full.clone(),
            })?;
            if t.shape() != *shape {
                return Err(CheckpointError::Shape {
                    path: path(),
                    name: full,
                    expected: vec![shape.0, shape.1],
                    found: vec![t.rows(), t.cols()],
                });
            }
            named.push((name.clone(), t.clone()));
        }
        Ok(Params::new(named))
    }

    /// Writes atomically: a temporary file in the same folder, then a rename, so a killed run
    /// never leaves a half-written checkpoint behind.
    pub fn save(&self, path: impl AsRef<Path>) -> Result<(), CheckpointError> {
        let path = path.as_ref();
        let io = |source| CheckpointError::Io {
            path: path.to_path_buf(),
            source,
        };
        let bytes: Vec<(String, Vec<u8>, Shape)> = self
            .tensors
            .iter()
            .map(|(name, t)| {
                let mut b = Vec::with_capacity(t.len() * std::mem::size_of::<T>());
                t.data().iter().for_each(|x| x.extend_le_bytes(&mut b));
                (name.clone(), b, t.shape())
            })
            .collect();
        let views = bytes.iter().map(|(name, b, (r, c))| {
            (
                name.as_str(),
                TensorView::new(T::DTYPE, vec![*r, *c], b).expect("sizes match by construction"),
            )
        });
        let mut metadata: HashMap<String, String> = self
            .metadata
            .iter()
            .filter(|(k, _)| k.as_str() != CHECKSUMS)
            .map(|(k, v)| (k.clone(), v.to_string()))
            .collect();
        metadata.insert(INTEGRITY.0.into(), serde_json::Value::from(INTEGRITY.1).to_string());
        let tensors: BTreeMap<&str, String> = bytes.iter().map(|(name, b, _)| (name.as_str(), xxh3(b))).collect();
        let checksums = serde_json::json!({"tensors": tensors, "metadata": metadata_hash(metadata.iter())});
        metadata.insert(CHECKSUMS.into(), checksums.to_string());
        let data = safetensors::serialize(views, Some(metadata)).map_err(|e| CheckpointError::Format {
            path: path.to_path_buf(),
            message: e.to_string(),
        })?;
        let tmp = path.with_extension("safetensors.tmp");
        std::fs::write(&tmp, data).map_err(io)?;
        std::fs::rename(&tmp, path).map_err(io)
    }

    pub fn load(path: impl AsRef<Path>) -> Result<Self, CheckpointError> {
        let path = path.as_ref().to_path_buf();
        let data = std::fs::read(&path).map_err(|source| CheckpointError::Io {
            path: path.clone(),
            source,
        })?;
        let format = |e: safetensors::SafeTensorError| CheckpointError::Format {
            path: path.clone(),
            message: e.to_string(),
        };
        let (_, header) = SafeTensors::read_metadata(&data).map_err(format)?;
        let st = SafeTensors::deserialize(&data).map_err(format)?;
        let mut metadata = BTreeMap::new();
        for (k, v) in header.metadata().iter().flatten() {
            let value = serde_json::from_str(v).unwrap_or_else(|_| serde_json::Value::String(v.clone()));
            metadata.insert(k.clone(), value);
        }
        let corrupt = |what: String| CheckpointError::Corrupt {
            path: path.clone(),
            what,
        };
        // No checksum table is corruption too: files written before Limber checked its files no
        // longer load unchecked, since damaged key names made a checked file pass for one of those
        // (fuzzing found it through both the table's key and the integrity marker's).
        let marked = metadata.remove(INTEGRITY.0).is_some();
        let Some(v) = metadata.remove(CHECKSUMS) else {
            return Err(corrupt(if marked {
                "the checksum table (it is gone)".into()
            } else {
                "the header (no checksum table: damaged, or written before Limber checked its files)".into()
            }));
        };
        let stored = header.metadata().as_ref().expect("a checksum entry means metadata");
        if v["metadata"].as_str() != Some(&metadata_hash(stored.iter())) {
            return Err(corrupt("the metadata".into()));
        }
        let sums: BTreeMap<String, String> =
            serde_json::from_value(v["tensors"].clone()).map_err(|_| corrupt("the checksum table".into()))?;
        let mut tensors = Vec::new();
        let mut names: Vec<String> = st.names().into_iter().map(String::from).collect();
        names.sort();
        for name in names {
            let view = st.tensor(&name).map_err(format)?;
            if view.dtype() != T::DTYPE {
                return Err(CheckpointError::Dtype {
                    path: path.clone(),
                    name,
                    expected: format!("{:?}", T::DTYPE),
                    found: format!("{:?}", view.dtype()),
                });
            }
            let shape = match *view.shape() {
                [n] => (1, n),
                [r, c] => (r, c),
                ref other => {
                    return Err(CheckpointError::Shape {
                        path: path.clone(),
                        name,
                        expected: vec![0, 0],
                        found: other.to_vec(),
                    })
                }
            };
            if sums.get(&name) != Some(&xxh3(view.data())) {
                return Err(corrupt(format!("tensor `{name}`")));
            }
            let size = std::mem::size_of::<T>();
            let values = view.data().chunks_exact(size).map(T::from_le_bytes).collect();
            tensors.push((name, Tensor::from_vec(values, shape)));
        }
        // A tensor the checksums list but the file lacks (its header edited) is corruption too.
        if let Some(name) = sums.keys().find(|n| !tensors.iter().any(|(t, _)| t == *n)) {
            return Err(corrupt(format!("the tensor list (`{name}` is gone)")));
        }
        Ok(Self {
            tensors,
            metadata,
            path,
        })
    }
}
