//! Which of BEHAVIOR's recipes of several inputs makes a thing an activity
//! wants, with what of the activity (team B, `household.rs`).
//!
//! A recipe (`knowledge::Recipe`, from the transition maps) fits an
//! activity when each of its input synsets is an object of the activity
//! there at the start (a substance also needs something that gives or
//! holds it), and where it is made is there too: a mixing tool and the
//! container the goal puts the made thing in (stirred), a machine of the
//! rule's synsets (run), or a container and a heat source of its synsets
//! (heated; a rule whose "heat source" is a freezer does not fit: nothing
//! here freezes a recipe). The first rule of the knowledge base that fits
//! is taken; BEHAVIOR lists alternatives (coffee stirred from instant
//! coffee, or run from beans in a coffee maker) and an activity holds the
//! inputs of one.
//!
//! Every object of an input's synset goes in (three strawberries for the
//! smoothie, where the rule asks for one): the activity put them there for
//! the recipe, and a plan that uses a chosen one of them would have to say
//! which.

use super::knowledge::{Knowledge, Recipe, RecipeHow};

/// A recipe as the activity makes it.
#[derive(Debug, Clone)]
pub(super) struct Chosen<'a> {
    pub rule: &'a Recipe,
    /// Its inputs among the activity's objects: substances, and things.
    pub substances: Vec<&'a str>,
    pub items: Vec<&'a str>,
    /// What it makes (the activity's `future` objects of its outputs).
    pub outputs: Vec<&'a str>,
    pub at: Made<'a>,
}

/// Where it is made.
#[derive(Debug, Clone)]
pub(super) enum Made<'a> {
    Stirred {
        tools: Vec<&'a str>,
        containers: Vec<&'a str>,
    },
    Machine(Vec<&'a str>),
    Heated {
        containers: Vec<&'a str>,
        sources: Vec<&'a str>,
    },
}

impl Made<'_> {
    /// The containers or machines it is made in.
    pub fn containers(&self) -> &[&str] {
        match self {
            Made::Stirred { containers, .. } | Made::Heated { containers, .. } => containers,
            Made::Machine(m) => m,
        }
    }
}

/// What the choice needs to know of the activity.
pub(super) struct Activity<'s, 'a> {
    pub kb: &'a Knowledge,
    /// Every object but the agent.
    pub objects: &'s [&'a str],
    pub synset: &'s dyn Fn(&str) -> &'a str,
    /// Scene objects (`inroom`): they do not move.
    pub fixed: &'s dyn Fn(&str) -> bool,
    pub future: &'s dyn Fn(&str) -> bool,
    /// Whether something gives or holds the substance at the start.
    pub provided: &'s dyn Fn(&str) -> bool,
    /// The containers the goal puts `y` in (`contains x y`, `inside y x`).
    pub goal_containers: &'s dyn Fn(&str) -> Vec<&'a str>,
}

/// The first recipe that makes `y` and fits the activity; Err(why none
/// does) when some recipe makes it, None when none does.
pub(super) fn choose<'a>(act: &Activity<'_, 'a>, y: &'a str) -> Option<Result<Chosen<'a>, String>> {
    let syn = (act.synset)(y);
    let mut why: Option<String> = None;
    // What the activity has first; then what another recipe makes (the
    // dough for the cookies: see [`intermediates`]).
    for made_too in [false, true] {
        for rule in act.kb.recipes_making(syn) {
            match fit(act, rule, y, made_too) {
                Ok(c) => return Some(Ok(c)),
                Err(e) => {
                    why.get_or_insert(e);
                }
            }
        }
    }
    why.map(Err)
}

/// The depth of a chain of recipes made for one goal: the cookies of the
/// dough of the melted butter.
const MAX_CHAIN: usize = 3;

/// What the activity's recipes need that it does not have and another
/// recipe makes, as objects to add to it (`(id, synset)`, made: `future`):
/// the sugar-cookie dough that the cookies are baked of, run in the mixer
/// from the flour and sugar the activity has. For each thing the goal
/// wants made (`goal_made`), the first recipe whose missing inputs are all
/// made so, to [`MAX_CHAIN`] deep. A stirred recipe is not taken for an
/// input: the goal names no container to stir it in.
pub(super) fn intermediates(kb: &Knowledge, synsets: &[&str], goal_made: &[&str]) -> Vec<(String, String)> {
    fn need(
        kb: &Knowledge,
        synsets: &[&str],
        syn: &str,
        depth: usize,
        top: bool,
        out: &mut Vec<String>,
    ) -> bool {
        let usable = |rule: &&Recipe| top || rule.how != RecipeHow::Stirred;
        let missing_of = |rule: &'_ Recipe, out: &[String]| -> Vec<String> {
            rule.inputs
                .iter()
                .filter(|i| !synsets.contains(&i.as_str()) && !out.contains(i))
                .cloned()
                .collect()
        };
        // A recipe of what is there needs nothing made.
        if kb
            .recipes_making(syn)
            .filter(usable)
            .any(|r| missing_of(r, out).is_empty())
        {
            return true;
        }
        if depth == 0 {
            return false;
        }
        for rule in kb.recipes_making(syn).filter(usable) {
            let missing = missing_of(rule, out);
            let mut add = out.to_vec();
            add.extend(missing.iter().cloned());
            if missing
                .iter()
                .all(|m| need(kb, synsets, m, depth - 1, false, &mut add))
            {
                *out = add;
                return true;
            }
        }
        false
    }
    let mut out: Vec<String> = Vec::new();
    for y in goal_made {
        let mut add = out.clone();
        if need(kb, synsets, y, MAX_CHAIN, true, &mut add) {
            out = add;
        }
    }
    out.into_iter().map(|s| (format!("{s}_1"), s)).collect()
}

fn fit<'a>(
    act: &Activity<'_, 'a>,
    rule: &'a Recipe,
    y: &'a str,
    made_too: bool,
) -> Result<Chosen<'a>, String> {
    let of = |synsets: &[String], movable: bool, made: bool| -> Vec<&'a str> {
        act.objects
            .iter()
            .copied()
            .filter(|o| (made || !(act.future)(o)) && synsets.iter().any(|s| s == (act.synset)(o)))
            .filter(|o| *o != y && (!movable || !(act.fixed)(o)))
            .collect()
    };
    let mut substances = Vec::new();
    let mut items = Vec::new();
    for input in &rule.inputs {
        let found = of(std::slice::from_ref(input), false, made_too);
        if found.is_empty() {
            return Err(format!(
                "recipe `{}` needs `{input}`, which the activity does not have",
                rule.name
            ));
        }
        for o in found {
            if act.kb.substance(input) {
                if !(act.future)(o) && !(act.provided)(o) {
                    return Err(format!(
                        "recipe `{}` needs `{o}`, which nothing of the activity gives or holds",
                        rule.name
                    ));
                }
                substances.push(o);
            } else if (act.fixed)(o) {
                return Err(format!(
                    "recipe `{}` needs `{o}`, which belongs to the scene",
                    rule.name
                ));
            } else {
                items.push(o);
            }
        }
    }
    let at = match &rule.how {
        RecipeHow::Stirred => {
            let tools: Vec<&str> = act
                .objects
                .iter()
                .copied()
                .filter(|o| !(act.fixed)(o) && act.kb.has("mixingTool", (act.synset)(o)))
                .collect();
            if tools.is_empty() {
                return Err(format!(
                    "recipe `{}` is stirred, and the activity has no mixing tool",
                    rule.name
                ));
            }
            let containers = (act.goal_containers)(y);
            if containers.is_empty() {
                return Err(format!(
                    "recipe `{}` is stirred in a container, and the goal does not say which",
                    rule.name
                ));
            }
            Made::Stirred { tools, containers }
        }
        RecipeHow::Machine(machines) => {
            let m = of(machines, false, false);
            if m.is_empty() {
                return Err(format!(
                    "recipe `{}` runs in a {}, which the activity does not have",
                    rule.name,
                    machines.join(" or ")
                ));
            }
            Made::Machine(m)
        }
        RecipeHow::Heated { containers, sources } => {
            let c = of(containers, true, false);
            let s: Vec<&str> = of(sources, false, false)
                .into_iter()
                .filter(|s| act.kb.has("heatSource", (act.synset)(s)))
                .collect();
            if c.is_empty() || s.is_empty() {
                return Err(format!(
                    "recipe `{}` is made in a {} at a {} (heated), which the activity does not have",
                    rule.name,
                    containers.join(" or "),
                    sources.join(" or ")
                ));
            }
            Made::Heated {
                containers: c,
                sources: s,
            }
        }
    };
    Ok(Chosen {
        rule,
        substances,
        items,
        outputs: vec![y],
        at,
    })
}
