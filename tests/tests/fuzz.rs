//! Seeded, bounded fuzzing of everything that reads outside input: the
//! message decoder (real messages of a run, mutated), patches (random ops on
//! a real tree: refused atomically or applied, never a panic), and scenario,
//! suite and robot files (the shipped ones, mutated). Each case runs under
//! `catch_unwind` so a panic names the input that caused it.

use hbt_deploy::mission::{MissionOptions, run_in_process};
use hbt_deploy::record::RecordEntry;
use hbt_protocol::codec::{decode, encode};
use hbt_protocol::message::Message;
use hbt_protocol::{NodeId, NodeKind, Patch, PatchId, PatchOp, Subtree, Tree};
use hbt_sim::SplitMix64;
use std::panic::{AssertUnwindSafe, catch_unwind};
use std::path::PathBuf;
use std::sync::Arc;

fn cafe_messages() -> Vec<Message> {
    let s = Arc::new(hbt_deploy::builtin::load("cafe").unwrap());
    let r = run_in_process(
        s,
        &MissionOptions {
            record: true,
            ..Default::default()
        },
        &mut |_| {},
    )
    .unwrap();
    r.record
        .into_iter()
        .filter_map(|e| match e {
            RecordEntry::Message { message, .. } => Some(message),
            _ => None,
        })
        .collect()
}

fn mutate(rng: &mut SplitMix64, bytes: &[u8]) -> Vec<u8> {
    let mut b = bytes.to_vec();
    match rng.below(5) {
        0 if !b.is_empty() => {
            let i = rng.below(b.len() as u64) as usize;
            b[i] ^= 1 << rng.below(8);
        }
        1 => b.truncate(rng.below(b.len() as u64 + 1) as usize),
        2 => {
            let i = rng.below(b.len() as u64 + 1) as usize;
            b.insert(i, rng.next_u64() as u8);
        }
        3 => b.extend((0..rng.below(64)).map(|_| rng.next_u64() as u8)),
        _ => {
            for _ in 0..1 + rng.below(8) {
                if !b.is_empty() {
                    let i = rng.below(b.len() as u64) as usize;
                    b[i] = rng.next_u64() as u8;
                }
            }
        }
    }
    b
}

#[test]
fn the_decoder_takes_mutated_messages_without_panicking() {
    let msgs = cafe_messages();
    assert!(msgs.len() > 40, "a café run passes {} messages", msgs.len());
    let mut rng = SplitMix64::new(7);
    let (mut ok, mut refused) = (0, 0);
    for round in 0..4000 {
        let m = &msgs[rng.below(msgs.len() as u64) as usize];
        let bytes = mutate(&mut rng, &encode(m).unwrap());
        let r = catch_unwind(|| decode(&bytes))
            .unwrap_or_else(|_| panic!("round {round}: decode panicked on {bytes:?}"));
        match r {
            // What decodes re-encodes: no half-built values.
            Ok(m2) => {
                encode(&m2).unwrap();
                ok += 1;
            }
            Err(e) => {
                assert!(!e.to_string().is_empty());
                refused += 1;
            }
        }
    }
    assert!(
        ok > 0 && refused > 0,
        "both outcomes were exercised: {ok} decoded, {refused} refused"
    );
}

fn random_subtree(rng: &mut SplitMix64, next: &mut u64, depth: u32) -> Subtree {
    *next += 1;
    let id = NodeId((7 << 48) | *next);
    let kind = match rng.below(4) {
        0 if depth < 3 => NodeKind::Sequence,
        1 if depth < 3 => NodeKind::Fallback,
        _ => NodeKind::Condition(hbt_protocol::Literal::pos(hbt_protocol::Atom::new(
            hbt_protocol::PredId(0),
            &[hbt_protocol::ObjId(0), hbt_protocol::ObjId(1)],
        ))),
    };
    let mut s = Subtree::leaf(id, kind.clone());
    if matches!(kind, NodeKind::Sequence | NodeKind::Fallback) {
        for _ in 0..rng.below(3) {
            s.children.push(random_subtree(rng, next, depth + 1));
        }
    }
    s
}

#[test]
fn random_patches_are_applied_or_refused_whole() {
    // The café's trees as they end, then random ops on them.
    let s = Arc::new(hbt_deploy::builtin::load("cafe").unwrap());
    let r = run_in_process(s, &Default::default(), &mut |_| {}).unwrap();
    let mut rng = SplitMix64::new(11);
    let mut next = 0u64;
    let (mut applied, mut refused) = (0, 0);
    for round in 0..3000 {
        let f = &r.final_trees[rng.below(r.final_trees.len() as u64) as usize];
        let mut tree = Tree::from_snapshot(f.version, &f.tree).unwrap();
        let ids: Vec<NodeId> = tree.preorder().into_iter().map(|s| tree.slot(s).id).collect();
        let pick = |rng: &mut SplitMix64| {
            if rng.below(5) == 0 {
                NodeId(rng.next_u64())
            } else {
                ids[rng.below(ids.len() as u64) as usize]
            }
        };
        let ops: Vec<PatchOp> = (0..1 + rng.below(3))
            .map(|_| match rng.below(4) {
                0 => PatchOp::Replace {
                    target: pick(&mut rng),
                    subtree: random_subtree(&mut rng, &mut next, 0),
                },
                1 => PatchOp::Insert {
                    parent: pick(&mut rng),
                    index: rng.below(6) as u32,
                    subtree: random_subtree(&mut rng, &mut next, 0),
                },
                2 => PatchOp::Remove {
                    target: pick(&mut rng),
                },
                _ => PatchOp::Move {
                    target: pick(&mut rng),
                    parent: pick(&mut rng),
                    index: rng.below(6) as u32,
                },
            })
            .collect();
        let patch = Patch {
            id: PatchId(round + 1),
            base_version: if rng.below(8) == 0 {
                tree.version() + 1
            } else {
                tree.version()
            },
            ops,
        };
        let before = (tree.version(), tree.snapshot());
        let res = catch_unwind(AssertUnwindSafe(|| tree.apply(&patch)))
            .unwrap_or_else(|_| panic!("round {round}: apply panicked on {patch:?}"));
        match res {
            Ok(a) => {
                assert_eq!(a.version, before.0 + 1);
                // Still a tree: it snapshots and rebuilds.
                Tree::from_snapshot(tree.version(), &tree.snapshot()).unwrap();
                applied += 1;
            }
            Err(_) => {
                assert_eq!(
                    (tree.version(), tree.snapshot()),
                    before,
                    "round {round}: a refused patch changed nothing"
                );
                refused += 1;
            }
        }
    }
    assert!(applied > 0 && refused > 0, "{applied} applied, {refused} refused");
}

#[test]
fn mutated_scenario_and_robot_files_load_or_say_why() {
    let root = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../deploy");
    let files: Vec<PathBuf> = [
        "scenarios/cafe.toml",
        "scenarios/apple_handover.toml",
        "bench/paper/s3.toml",
    ]
    .iter()
    .map(|f| root.join(f))
    .collect();
    let kinds: Vec<(PathBuf, String)> = ["robots/arm.toml", "robots/quadruped.toml", "robots/drone.toml"]
        .iter()
        .map(|f| (root.join(f), std::fs::read_to_string(root.join(f)).unwrap()))
        .collect();
    let mut rng = SplitMix64::new(3);
    for round in 0..600 {
        let dir = tempfile::tempdir().unwrap();
        std::fs::create_dir(dir.path().join("robots")).unwrap();
        // Mutate one file: the scenario or one of the kinds it loads.
        let which = rng.below(4) as usize;
        let scn_path = &files[rng.below(files.len() as u64) as usize];
        let mut scn_text = std::fs::read_to_string(scn_path).unwrap();
        for (i, (p, text)) in kinds.iter().enumerate() {
            let mut text = text.clone();
            if which == i {
                text = String::from_utf8_lossy(&mutate(&mut rng, text.as_bytes())).into_owned();
            }
            std::fs::write(dir.path().join("robots").join(p.file_name().unwrap()), text).unwrap();
        }
        if which == 3 {
            scn_text = String::from_utf8_lossy(&mutate(&mut rng, scn_text.as_bytes())).into_owned();
        }
        let path = dir.path().join("scenarios").join("x.toml");
        let r = catch_unwind(AssertUnwindSafe(|| {
            let a = hbt_protocol::load::load_suite_text(path.clone(), scn_text.clone(), Default::default())
                .map(|_| ());
            let b =
                hbt_protocol::load::load_scenario_text(path.clone(), scn_text.clone(), Default::default())
                    .map(|_| ());
            (a, b)
        }))
        .unwrap_or_else(|_| panic!("round {round}: loading panicked on {scn_text}"));
        for e in [r.0.err(), r.1.err()].into_iter().flatten() {
            let msg = e.to_string();
            assert!(
                msg.contains(".toml"),
                "round {round}: the error names the file: {msg}"
            );
        }
    }
}

/// Mutated messages of a real run that still decode are checked against the
/// domain (`hbt_protocol::validate`); those it refuses never reach a role,
/// and those it passes are fed to the sim, an agent and Alex, which must
/// take them without panicking (refusing what does not fit their state,
/// and then unchanged: a refused patch leaves the tree as it was).
#[test]
fn valid_mutated_messages_never_crash_the_roles() {
    use hbt_deploy::mission::Team;
    use hbt_protocol::validate::validate;
    let msgs = cafe_messages();
    let s = Arc::new(hbt_deploy::builtin::load("cafe").unwrap());
    let d = s.domain.clone();
    // Every message of a real run is valid.
    for m in &msgs {
        validate(m, &d).unwrap_or_else(|e| panic!("a real message refused: {e}: {m:?}"));
    }
    let mut team = Team::assemble(&s, 0).unwrap();
    let patches = team.alex.initialize().unwrap();
    for p in &patches {
        let ack = team.agents[p.robot.index()].on_patch(p);
        team.alex.on_ack(&ack);
    }
    let mut rng = SplitMix64::new(11);
    let (mut fed, mut refused) = (0, 0);
    for round in 0..3000 {
        let m = &msgs[rng.below(msgs.len() as u64) as usize];
        let bytes = mutate(&mut rng, &encode(m).unwrap());
        let Ok(m2) = decode(&bytes) else {
            continue;
        };
        if let Err(e) = validate(&m2, &d) {
            assert!(!e.field.is_empty() && !e.reason.is_empty());
            refused += 1;
            continue;
        }
        fed += 1;
        let r = catch_unwind(AssertUnwindSafe(|| match &m2 {
            Message::Tick(t) => {
                let r = t.observation.robot.index();
                team.agents[r].on_tick(t);
            }
            Message::Patch(p) => {
                let agent = &mut team.agents[p.robot.index()];
                let before = agent.tree().clone();
                let ack = agent.on_patch(p);
                if ack.result.is_err() {
                    assert_eq!(*agent.tree(), before, "a refused patch changed the tree: {p:?}");
                }
            }
            Message::Report(r) => {
                team.alex.on_report(r);
                let _ = team.alex.end_tick();
            }
            Message::Ack(a) => team.alex.on_ack(a),
            Message::Join(j) => team.alex.on_join(j),
            // A command changes nothing of the world until its tick ends
            // (a refused one never does).
            Message::Commands(c) => {
                for cmd in &c.cmds {
                    let before = team.sim.state().clone();
                    team.sim.on_command(cmd.clone());
                    assert_eq!(*team.sim.state(), before);
                }
            }
            Message::Command(c) => {
                let before = team.sim.state().clone();
                team.sim.on_command(c.clone());
                assert_eq!(*team.sim.state(), before);
            }
            _ => {}
        }));
        assert!(r.is_ok(), "round {round}: a role panicked on {m2:?}");
    }
    assert!(
        fed > 0 && refused > 0,
        "both outcomes were exercised: {fed} fed, {refused} refused"
    );
}
