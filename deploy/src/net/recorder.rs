//! The record of a distributed run (`hbt run --record DIR` without
//! `--in-process`): the launcher listens to every robot key and `alex/done`
//! and keeps each message in arrival order with the tick it belongs to, plus
//! every tree version, rebuilt as Alex rebuilds his mirrors (a robot's own
//! patches from its reports, Alex's patches as they go out), and what each
//! robot's tree returned at each tick (the agents' `trace`), and Alex's
//! decisions (its `events`). The robots' events stay in their own output
//! (the view takes them from their reports).

use crate::record::{RecordEntry, TreeMirrors};
use hbt_protocol::Domain;
use hbt_protocol::keys::Keys;
use hbt_protocol::message::Message;

pub struct NetRecorder {
    keys: Keys,
    mirrors: TreeMirrors,
    tick: u64,
    pub entries: Vec<RecordEntry>,
}

impl NetRecorder {
    pub fn new(keys: Keys, d: &Domain) -> NetRecorder {
        NetRecorder {
            keys,
            mirrors: TreeMirrors::new(d),
            tick: 0,
            entries: Vec::new(),
        }
    }

    /// The keys to listen on.
    pub fn keys(&self) -> Vec<String> {
        ["tick", "cmd", "report", "patch", "ack", "trace"]
            .iter()
            .map(|leaf| self.keys.all_robots(leaf))
            .chain([self.keys.alex("done"), self.keys.alex("events")])
            .collect()
    }

    /// Takes one message seen on `key`.
    pub fn on_message(&mut self, key: &str, msg: &Message) {
        // What a robot's tree returned, node by node (`hbt agent --trace`).
        if let Message::Trace(t) = msg {
            if let Some(robot) = self.keys.robot_of(key) {
                self.entries.push(RecordEntry::Ticked {
                    tick: t.tick,
                    robot: robot.to_string(),
                    statuses: t.statuses.clone(),
                });
            }
            return;
        }
        // One of Alex's decisions (`hbt coordinator --events`).
        if let Message::Event(e) = msg {
            self.entries.push(RecordEntry::Event { event: e.clone() });
            return;
        }
        match msg {
            Message::Tick(t) => self.tick = self.tick.max(t.tick),
            Message::Report(r) => self.tick = self.tick.max(r.tick),
            Message::Commands(c) => self.tick = self.tick.max(c.tick),
            _ => {}
        }
        let leaf = key.rsplit('/').next().unwrap_or("");
        let who = self.keys.robot_of(key).unwrap_or_default().to_string();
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
        let versions = self.mirrors.versions(self.tick, msg);
        self.entries.extend(versions);
    }
}
