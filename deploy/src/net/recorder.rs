//! The record of a distributed run (`hbt run --record DIR` without
//! `--in-process`): the launcher listens to every robot key and `alex/done`
//! and keeps each message in arrival order with the tick it belongs to, plus
//! every tree version, rebuilt as Alex rebuilds his mirrors (a robot's own
//! patches from its reports, Alex's patches as they go out). Events are not
//! in it: each role prints its own.

use crate::mission::RecordEntry;
use hbt_protocol::keys::Keys;
use hbt_protocol::message::Message;
use hbt_protocol::{Domain, Tree};

pub struct NetRecorder {
    keys: Keys,
    robots: Vec<String>,
    trees: Vec<Tree>,
    tick: u64,
    pub entries: Vec<RecordEntry>,
}

impl NetRecorder {
    pub fn new(keys: Keys, d: &Domain) -> NetRecorder {
        NetRecorder {
            keys,
            robots: d.robots.iter().map(|r| r.name.clone()).collect(),
            trees: vec![Tree::new(); d.robots.len()],
            tick: 0,
            entries: Vec::new(),
        }
    }

    /// The keys to listen on.
    pub fn keys(&self) -> Vec<String> {
        ["tick", "cmd", "report", "patch", "ack"]
            .iter()
            .map(|leaf| self.keys.all_robots(leaf))
            .chain(std::iter::once(self.keys.alex("done")))
            .collect()
    }

    /// Takes one message seen on `key`.
    pub fn on_message(&mut self, key: &str, msg: &Message) {
        match msg {
            Message::Tick(t) => self.tick = self.tick.max(t.tick),
            Message::Report(r) => self.tick = self.tick.max(r.tick),
            Message::Commands(c) => self.tick = self.tick.max(c.tick),
            _ => {}
        }
        let robot = self.keys.robot_of(key).map(str::to_string);
        let leaf = key.rsplit('/').next().unwrap_or("");
        let who = robot.clone().unwrap_or_default();
        let (from, to) = match leaf {
            "tick" => ("sim".to_string(), who.clone()),
            "cmd" => (who.clone(), "sim".to_string()),
            "report" | "ack" => (who.clone(), "alex".to_string()),
            "patch" => ("alex".to_string(), who.clone()),
            "done" => ("alex".to_string(), "sim".to_string()),
            other => (who.clone(), other.to_string()),
        };
        self.entries.push(RecordEntry::Message {
            tick: self.tick,
            from,
            to,
            message: msg.clone(),
        });
        let Some(i) = robot.and_then(|r| self.robots.iter().position(|x| *x == r)) else {
            return;
        };
        let patches: Vec<&hbt_protocol::Patch> = match msg {
            Message::Report(r) => r.local.iter().flat_map(|l| l.patches.iter()).collect(),
            Message::Patch(p) => vec![&p.patch],
            _ => vec![],
        };
        let before = self.trees[i].version();
        for p in patches {
            // A patch the robot refused is refused here too: same rules.
            let _ = self.trees[i].apply(p);
        }
        if self.trees[i].version() != before {
            self.entries.push(RecordEntry::Tree {
                tick: self.tick,
                robot: self.robots[i].clone(),
                version: self.trees[i].version(),
                tree: self.trees[i].snapshot(),
            });
        }
    }
}
