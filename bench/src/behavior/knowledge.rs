//! What BEHAVIOR-1K's knowledge base says of a synset that the conversion
//! needs: whether it can be opened, whether it is a substance (water,
//! stains, dust: not an object a robot carries), and for the manipulator
//! (team B) every other property (toggleable, heatSource, cookable, ...)
//! and which tool removes which substance. Read from the `bddl` package's
//! `generated_data/properties_to_synsets.json` and
//! `remover_synset_mapping.json`, beside its `activity_definitions/`.

use std::collections::{HashMap, HashSet};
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
    /// Every property of properties_to_synsets.json -> its synsets.
    properties: HashMap<String, HashSet<String>>,
    /// Tool synset -> how it removes substances (None: no mapping file).
    removers: Option<HashMap<String, Remover>>,
    /// What a washing machine washes off (transition_map/tm_jsons/
    /// washer.json): substance synset -> the agents it needs inside, any
    /// one (empty: water alone); absent or null: it does not.
    washing: HashMap<String, Vec<String>>,
    /// Recipes of several inputs (transition_map/tm_jsons/: mixing_stick,
    /// single_toggleable_machine, heat_cook), in the files' order.
    recipes: Vec<Recipe>,
}

/// One of BEHAVIOR's transition rules that makes things of several inputs.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Recipe {
    /// The rule's name (`lemonade`, `sugar_cookies`, `drip_coffee_0`).
    pub name: String,
    pub how: RecipeHow,
    /// Input synsets (objects and substances alike).
    pub inputs: Vec<String>,
    /// Output synsets.
    pub outputs: Vec<String>,
}

/// Where and how a recipe is made.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum RecipeHow {
    /// Stirred in a container with a mixing tool in hand (mixing_stick.json).
    Stirred,
    /// In a machine switched on, any of these synsets
    /// (single_toggleable_machine.json: a blender, a coffee maker).
    Machine(Vec<String>),
    /// Heated in a container of one of `containers` at a heat source of one
    /// of `sources` (heat_cook.json: cookies on a cookie sheet in the oven).
    Heated {
        containers: Vec<String>,
        sources: Vec<String>,
    },
}

/// What one cleaning tool removes (remover_synset_mapping.json): per
/// substance (its category, `stain`), the liquids it must be soaked with,
/// any one of them (empty: it removes it dry); substances it does not list
/// take the default for visual or physical substances (`None`: it does not
/// remove them). Conditions other than soaking (a vacuum must be switched
/// on) make the rule unusable here.
#[derive(Debug, Clone, Default)]
pub struct Remover {
    pub conditions: HashMap<String, Option<Vec<String>>>,
    pub default_visual: Option<Vec<String>>,
    pub default_physical: Option<Vec<String>>,
}

/// How a tool removes a substance.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum Removal {
    Dry,
    /// Soaked with any one of these liquids (categories).
    Soaked(Vec<String>),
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
        let mut properties = HashMap::new();
        let obj = v
            .as_object()
            .ok_or_else(|| format("not an object of property -> synsets".into()))?;
        for key in obj.keys() {
            properties.insert(key.clone(), set(key)?);
        }
        let removers_path = path.with_file_name("remover_synset_mapping.json");
        let removers = if removers_path.is_file() {
            Some(read_removers(&removers_path)?)
        } else {
            None
        };
        let washer_path = path.with_file_name("transition_map/tm_jsons/washer.json");
        let washing = if washer_path.is_file() {
            read_washing(&washer_path)?
        } else {
            HashMap::new()
        };
        let mut recipes = Vec::new();
        for (file, how) in [
            ("mixing_stick.json", "stirred"),
            ("single_toggleable_machine.json", "machine"),
            ("heat_cook.json", "heated"),
        ] {
            let p = path.with_file_name("transition_map/tm_jsons").join(file);
            if p.is_file() {
                recipes.extend(read_recipes(&p, how)?);
            }
        }
        Ok(Knowledge {
            openable: set("openable")?,
            substance: set("substance")?,
            properties,
            removers,
            washing,
            recipes,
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

    /// Whether the knowledge base gives `synset` the property (`toggleable`,
    /// `heatSource`, `cookable`, ...).
    pub fn has(&self, property: &str, synset: &str) -> bool {
        self.properties.get(property).is_some_and(|s| s.contains(synset))
    }

    /// Whether the remover mapping was found beside the properties.
    pub fn knows_removers(&self) -> bool {
        self.removers.is_some()
    }

    /// What a washing machine needs inside to wash `substance` off (agent
    /// synsets, any one; empty: water alone), if it washes it off.
    pub fn washing(&self, substance: &str) -> Option<&[String]> {
        self.washing.get(substance).map(Vec::as_slice)
    }

    /// The recipes of several inputs that make `synset`.
    pub fn recipes_making<'a>(&'a self, synset: &'a str) -> impl Iterator<Item = &'a Recipe> + 'a {
        self.recipes
            .iter()
            .filter(move |r| r.outputs.iter().any(|o| o == synset))
    }

    /// How `tool` removes `substance` (synsets), if it does.
    pub fn removal(&self, tool: &str, substance: &str) -> Option<Removal> {
        let r = self.removers.as_ref()?.get(tool)?;
        let cat = substance.split('.').next().unwrap_or(substance);
        let cond = match r.conditions.get(cat) {
            Some(c) => c.clone(),
            None if self.has("visualSubstance", substance) => r.default_visual.clone(),
            None => r.default_physical.clone(),
        }?;
        Some(if cond.is_empty() {
            Removal::Dry
        } else {
            Removal::Soaked(cond)
        })
    }
}

/// A JSON file of the knowledge base.
fn read_json(path: &Path) -> Result<serde_json::Value, KnowledgeError> {
    let text = std::fs::read_to_string(path).map_err(|error| KnowledgeError::Read {
        path: path.to_path_buf(),
        error,
    })?;
    serde_json::from_str(&text).map_err(|e| KnowledgeError::Format {
        path: path.to_path_buf(),
        message: e.to_string(),
    })
}

/// A transition map of recipes: a list of {rule_name, input_synsets: {synset:
/// count}, output_synsets: {...}, and `machine` or `container` and
/// `heat_source` ({synset: count})}.
fn read_recipes(path: &Path, how: &str) -> Result<Vec<Recipe>, KnowledgeError> {
    let format = |message: String| KnowledgeError::Format {
        path: path.to_path_buf(),
        message,
    };
    let v = read_json(path)?;
    let list = v.as_array().ok_or_else(|| format("not a list of rules".into()))?;
    let keys = |r: &serde_json::Value, k: &str, name: &str| -> Result<Vec<String>, KnowledgeError> {
        match r.get(k) {
            None | Some(serde_json::Value::Null) => Ok(Vec::new()),
            Some(serde_json::Value::Object(m)) => Ok(m.keys().cloned().collect()),
            Some(_) => Err(format(format!(
                "rule `{name}`: `{k}` is not an object of synset -> count"
            ))),
        }
    };
    let mut out = Vec::new();
    for r in list {
        let name = r
            .get("rule_name")
            .and_then(|n| n.as_str())
            .ok_or_else(|| format("a rule has no `rule_name`".into()))?
            .to_string();
        let how = match how {
            "stirred" => RecipeHow::Stirred,
            "machine" => RecipeHow::Machine(keys(r, "machine", &name)?),
            _ => RecipeHow::Heated {
                containers: keys(r, "container", &name)?,
                sources: keys(r, "heat_source", &name)?,
            },
        };
        out.push(Recipe {
            inputs: keys(r, "input_synsets", &name)?,
            outputs: keys(r, "output_synsets", &name)?,
            how,
            name,
        });
    }
    Ok(out)
}

/// washer.json: substance synset -> agent synsets, or null.
fn read_washing(path: &Path) -> Result<HashMap<String, Vec<String>>, KnowledgeError> {
    let format = |message: String| KnowledgeError::Format {
        path: path.to_path_buf(),
        message,
    };
    let v = read_json(path)?;
    let map = v
        .as_object()
        .ok_or_else(|| format("not an object of substance -> agents".into()))?;
    let mut out = HashMap::new();
    for (s, agents) in map {
        if agents.is_null() {
            continue;
        }
        let list = agents
            .as_array()
            .ok_or_else(|| format(format!("`{s}`: not a list of agents or null")))?
            .iter()
            .map(|a| {
                a.as_str()
                    .map(str::to_string)
                    .ok_or_else(|| format(format!("`{s}`: an agent is not a string")))
            })
            .collect::<Result<Vec<_>, _>>()?;
        out.insert(s.clone(), list);
    }
    Ok(out)
}

/// remover_synset_mapping.json: tool -> {conditions: {substance: [[1,
/// liquid], ...]}, default_visual_conditions, default_physical_conditions}.
fn read_removers(path: &Path) -> Result<HashMap<String, Remover>, KnowledgeError> {
    let format = |message: String| KnowledgeError::Format {
        path: path.to_path_buf(),
        message,
    };
    let v = read_json(path)?;
    let tools = v
        .as_object()
        .ok_or_else(|| format("not an object of tool -> conditions".into()))?;
    // A list of [kind, value] conditions: kind 1 is "soaked with value";
    // any other kind makes the rule unusable (None); null is None.
    let conditions = |tool: &str, c: &serde_json::Value| -> Result<Option<Vec<String>>, KnowledgeError> {
        if c.is_null() {
            return Ok(None);
        }
        let list = c
            .as_array()
            .ok_or_else(|| format(format!("`{tool}`: conditions are not a list")))?;
        let mut liquids = Vec::new();
        for pair in list {
            match pair.as_array().map(Vec::as_slice) {
                Some([k, l]) if k.as_u64() == Some(1) && l.is_string() => {
                    liquids.push(l.as_str().unwrap_or_default().to_string())
                }
                Some([k, _]) if k.is_u64() => return Ok(None),
                _ => return Err(format(format!("`{tool}`: a condition is not [kind, value]"))),
            }
        }
        Ok(Some(liquids))
    };
    let mut out = HashMap::new();
    for (tool, r) in tools {
        let mut rem = Remover {
            default_visual: conditions(tool, &r["default_visual_conditions"])?,
            default_physical: conditions(tool, &r["default_physical_conditions"])?,
            ..Default::default()
        };
        if let Some(c) = r.get("conditions").and_then(|c| c.as_object()) {
            for (s, cond) in c {
                rem.conditions.insert(s.clone(), conditions(tool, cond)?);
            }
        }
        out.insert(tool.clone(), rem);
    }
    Ok(out)
}
