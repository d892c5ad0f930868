//! What BEHAVIOR-1K's knowledge base says of a synset that the conversion
//! needs: whether it can be opened, and whether it is a substance (water,
//! stains, dust: not an object a robot carries). Read from the `bddl`
//! package's `generated_data/properties_to_synsets.json`, beside its
//! `activity_definitions/`.

use std::collections::HashSet;
use std::path::{Path, PathBuf};

#[derive(Debug, thiserror::Error)]
pub enum KnowledgeError {
    #[error("{path}: {error} (the bddl package's generated_data/ holds it: `pip install bddl`)")]
    Read { path: PathBuf, error: std::io::Error },
    #[error("{path}: {message}")]
    Format { path: PathBuf, message: String },
}

#[derive(Debug, Clone, Default)]
pub struct Knowledge {
    openable: HashSet<String>,
    substance: HashSet<String>,
}

impl Knowledge {
    /// From `properties_to_synsets.json` (property -> synsets).
    pub fn read(path: &Path) -> Result<Knowledge, KnowledgeError> {
        let text = std::fs::read_to_string(path).map_err(|error| KnowledgeError::Read {
            path: path.to_path_buf(),
            error,
        })?;
        let format = |message: String| KnowledgeError::Format {
            path: path.to_path_buf(),
            message,
        };
        let v: serde_json::Value = serde_json::from_str(&text).map_err(|e| format(e.to_string()))?;
        let set = |key: &str| -> Result<HashSet<String>, KnowledgeError> {
            v.get(key)
                .and_then(|s| s.as_array())
                .ok_or_else(|| format(format!("no `{key}` list of synsets")))?
                .iter()
                .map(|s| {
                    s.as_str()
                        .map(str::to_string)
                        .ok_or_else(|| format(format!("`{key}` holds a non-string")))
                })
                .collect()
        };
        Ok(Knowledge {
            openable: set("openable")?,
            substance: set("substance")?,
        })
    }

    /// The knowledge file of the `bddl` package whose `activity_definitions/`
    /// is `activities`.
    pub fn beside(activities: &Path) -> PathBuf {
        activities
            .parent()
            .unwrap_or(Path::new("."))
            .join("generated_data/properties_to_synsets.json")
    }

    pub fn openable(&self, synset: &str) -> bool {
        self.openable.contains(synset)
    }

    pub fn substance(&self, synset: &str) -> bool {
        self.substance.contains(synset)
    }
}
