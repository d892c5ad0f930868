//! LLM-MCTS's prior (Zhao et al. 2023): at each decision step the model picks
//! the most promising of the root's candidate joint actions; MCTS expands
//! that one first and weighs it in PUCT (`hbt_baselines::mcts`). An answer
//! that is not a valid choice goes back with the error; after that the step
//! is searched without a prior (counted as a fallback).

use hbt_baselines::{Joint, Prior};
use hbt_coordinator::llm::{ChatBackend, LlmStats, MCTS_PRIOR_PROMPT_V1, converse};
use hbt_protocol::{AtomSet, Domain, Literal};
use std::sync::Arc;

/// The weight of the model's choice against 1 for every other candidate.
pub const CHOICE_WEIGHT: f64 = 9.0;

/// The most candidates the prompt lists (the rest keep weight 1).
const MAX_OPTIONS: usize = 32;

pub struct LlmPrior {
    backend: Box<dyn ChatBackend>,
    domain: Arc<Domain>,
    goal: Vec<Literal>,
    pub stats: LlmStats,
}

impl LlmPrior {
    pub fn new(backend: Box<dyn ChatBackend>, domain: Arc<Domain>, goal: Vec<Literal>) -> LlmPrior {
        LlmPrior {
            backend,
            domain,
            goal,
            stats: LlmStats::default(),
        }
    }
}

impl Prior for LlmPrior {
    fn weights(&mut self, state: &AtomSet, options: &[Joint]) -> Option<Vec<f64>> {
        let d = &self.domain;
        let shown = options.len().min(MAX_OPTIONS);
        let lines: Vec<String> = options[..shown]
            .iter()
            .enumerate()
            .map(|(i, j)| {
                let acts: Vec<String> = j.iter().flatten().map(|a| d.fmt_action(a)).collect();
                format!("{i}: {}", acts.join(" + "))
            })
            .collect();
        let goal: Vec<String> = self.goal.iter().map(|g| d.fmt_lit(g)).collect();
        let prompt = MCTS_PRIOR_PROMPT_V1
            .replace("{{goal}}", &goal.join(", "))
            .replace("{{state}}", &hbt_coordinator::llm::facts(d, state))
            .replace("{{options}}", &lines.join("\n"));
        // The moves shown are the only choices; the reason is bounded.
        let schema = serde_json::json!({
            "type": "object",
            "properties": {
                "choice": {"type": "integer", "enum": (0..shown).collect::<Vec<_>>()},
                "reason": {"type": "string", "maxLength": 200}
            },
            "required": ["choice", "reason"],
            "additionalProperties": false
        });
        let choice = converse(&mut *self.backend, &mut self.stats, &prompt, &schema, |v| match v
            .get("choice")
            .and_then(|c| c.as_u64())
        {
            Some(c) if (c as usize) < shown => Ok(c as usize),
            Some(c) => Err(format!("there is no move {c} (moves 0 to {})", shown - 1)),
            None => Err("the answer has no \"choice\" number".into()),
        });
        match choice {
            Ok(c) => {
                let mut w = vec![1.0; options.len()];
                w[c] = CHOICE_WEIGHT;
                Some(w)
            }
            Err(_) => {
                self.stats.fallbacks += 1;
                None
            }
        }
    }
}
