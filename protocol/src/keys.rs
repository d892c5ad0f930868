//! The Zenoh key expressions of a mission, in one place. Every key starts with
//! `hbt/<mission>/`, so two missions on one network never see each other.
//!
//! | key | publisher -> subscriber | payload ([`crate::message::Message`]) |
//! |---|---|---|
//! | `robot/<name>/tick` | sim -> agent | `Join` (first: observation + static facts), then `Tick` |
//! | `robot/<name>/cmd` | agent -> sim | `Commands` (after each tick; after a patch that halted or started an action within the tick) |
//! | `robot/<name>/report` | agent -> Alex | `Join`, then `Report` each tick |
//! | `robot/<name>/patch` | Alex -> agent | `Patch` |
//! | `robot/<name>/ack` | agent -> Alex | `Ack` |
//! | `robot/<name>/tree` | agent -> Alex (query) | Alex answers `TreeState` (when the robot joins or rejoins) |
//! | `robot/<name>/final` | agent -> launcher | `FinalTree` (when the mission ends) |
//! | `alex/done` | Alex -> sim | `AlexDone` (initialization, then each tick answered) |
//! | `alex/summary` | Alex -> launcher | `AlexSummary` (when the mission ends) |
//! | `sim/roster` | sim -> Alex | `Roster` (each tick, and when a robot goes) |
//! | `sim/end` | sim -> all | `End` |
//! | `robot/<name>/exec/command` | agent -> the robot's executor | JSON (`crate::exec`): `start`, `halt`, `sync`, `end` |
//! | `robot/<name>/exec/report` | the robot's executor -> agent | JSON (`crate::exec`): `status`, `perception` |
//! | `alive/<role>[/<name>]` | liveliness tokens: `sim` (also `hbt mission`), `alex`, `robot/<name>`, `robot/<name>/exec` (its executor), `launcher` |

/// The keys of one mission.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct Keys {
    prefix: String,
}

impl Keys {
    /// Mission ids are key-expression chunks: no `/`, `*`, `$`, `?` or `#`.
    pub fn new(mission: &str) -> Result<Keys, String> {
        if mission.is_empty() || mission.contains(['/', '*', '$', '?', '#']) {
            return Err(format!(
                "mission id `{mission}` must be non-empty and free of / * $ ? #"
            ));
        }
        Ok(Keys {
            prefix: format!("hbt/{mission}"),
        })
    }

    pub fn prefix(&self) -> &str {
        &self.prefix
    }

    /// The mission id.
    pub fn mission(&self) -> &str {
        self.prefix.strip_prefix("hbt/").unwrap_or(&self.prefix)
    }

    pub fn robot(&self, name: &str, leaf: &str) -> String {
        format!("{}/robot/{name}/{leaf}", self.prefix)
    }

    /// `robot/*/<leaf>`: every robot's key of that kind.
    pub fn all_robots(&self, leaf: &str) -> String {
        format!("{}/robot/*/{leaf}", self.prefix)
    }

    pub fn alex(&self, leaf: &str) -> String {
        format!("{}/alex/{leaf}", self.prefix)
    }

    pub fn sim_end(&self) -> String {
        format!("{}/sim/end", self.prefix)
    }

    pub fn sim_roster(&self) -> String {
        format!("{}/sim/roster", self.prefix)
    }

    pub fn alive(&self, role: &str) -> String {
        format!("{}/alive/{role}", self.prefix)
    }

    pub fn alive_robot(&self, name: &str) -> String {
        format!("{}/alive/robot/{name}", self.prefix)
    }

    /// The liveliness token of a robot's executor (`--adapter exec`).
    pub fn alive_executor(&self, name: &str) -> String {
        format!("{}/alive/robot/{name}/exec", self.prefix)
    }

    pub fn all_alive(&self) -> String {
        format!("{}/alive/**", self.prefix)
    }

    /// A key nobody answers queries on: a query there comes back once the
    /// router has taken everything sent before it (see `Bus::close`).
    pub fn flush(&self) -> String {
        format!("{}/flush", self.prefix)
    }

    /// Every key of the mission.
    pub fn everything(&self) -> String {
        format!("{}/**", self.prefix)
    }

    /// The robot name in `.../robot/<name>/...`, if the key has one.
    pub fn robot_of<'a>(&self, key: &'a str) -> Option<&'a str> {
        let rest = key.strip_prefix(&self.prefix)?.strip_prefix("/robot/")?;
        rest.split('/').next()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn keys() {
        let k = Keys::new("m1").unwrap();
        assert_eq!(k.robot("arm", "patch"), "hbt/m1/robot/arm/patch");
        assert_eq!(k.robot_of("hbt/m1/robot/arm/patch"), Some("arm"));
        assert_eq!(k.robot_of("hbt/m2/robot/arm/patch"), None);
        assert!(Keys::new("a/b").is_err());
        assert!(Keys::new("").is_err());
    }
}
