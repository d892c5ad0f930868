//! BehaviorTree.CPP XML, DOT and Mermaid: what we export reads back as the
//! same tree (ids, kinds, provenance), and foreign or broken XML gives the line.

use hbt_deploy::mission::Team;
use hbt_interchange::{from_btcpp_xml, to_btcpp_xml, to_dot, to_mermaid, to_svg};
use hbt_protocol::{NodeKind, RobotIdx, Subtree};
use hbt_tests::cafe_initialized;
use std::sync::Arc;

fn count(t: &Subtree, f: &dyn Fn(&Subtree) -> bool) -> usize {
    f(t) as usize + t.children.iter().map(|c| count(c, f)).sum::<usize>()
}

/// The café right after Alex delegated: the arm waits, the rover has the
/// delegated subtree.
fn cafe_mid_run() -> (Arc<hbt_protocol::Scenario>, Vec<(String, Subtree)>) {
    let (
        scn,
        Team {
            mut sim,
            mut agents,
            mut alex,
            ..
        },
    ) = cafe_initialized();
    for (i, a) in agents.iter_mut().enumerate() {
        let rep = a.on_tick(&sim.tick_msg(RobotIdx(i as u16)));
        alex.on_report(&rep);
    }
    for p in alex.end_tick().unwrap() {
        assert!(agents[p.robot.index()].on_patch(&p).result.is_ok());
    }
    let trees = agents
        .iter()
        .map(|a| {
            (
                scn.domain.robots[a.robot().index()].name.clone(),
                a.tree().snapshot(),
            )
        })
        .collect();
    (scn, trees)
}

#[test]
fn exported_xml_reads_back_as_the_same_trees() {
    let (scn, trees) = cafe_mid_run();
    let d = &scn.domain;
    assert_eq!(
        count(&trees[0].1, &|n| matches!(n.kind, NodeKind::Wait { .. })),
        1,
        "the arm waits"
    );
    let refs: Vec<(&str, &Subtree)> = trees.iter().map(|(n, t)| (n.as_str(), t)).collect();
    let xml = to_btcpp_xml(&refs, d);
    assert!(xml.contains("<root BTCPP_format=\"4\""), "{xml}");
    assert!(xml.contains("<BehaviorTree ID=\"arm\">") && xml.contains("<BehaviorTree ID=\"rover\">"));
    assert!(
        xml.contains("<WaitFor name=") && xml.contains("helper=\"rover\""),
        "{xml}"
    );
    assert!(
        xml.contains("delegated d1 from arm: on(bottle, counter)"),
        "the delegated subtree is marked: {xml}"
    );
    assert!(
        xml.contains("<TreeNodesModel>")
            && xml.contains("<Action ID=\"PutOn\"><input_port name=\"robot\"/><input_port name=\"o\"/>"),
        "{xml}"
    );
    let back = from_btcpp_xml(&xml, d).unwrap();
    assert_eq!(back, trees);
}

#[test]
fn negative_conditions_and_empty_roots_round_trip() {
    // S1/T12 ends with `not closed(cabinet)` in the tree (under an Inverter).
    let suites = hbt_deploy::builtin::paper_suites().unwrap();
    let s = Arc::new(suites[0].iter().find(|s| s.name == "S1/T12").unwrap().clone());
    let r = hbt_deploy::mission::run_in_process(s.clone(), &Default::default(), &mut |_| {}).unwrap();
    let t = &r.final_trees[0].tree;
    assert!(count(t, &|n| matches!(&n.kind, NodeKind::Condition(l) if !l.positive)) > 0);
    let xml = to_btcpp_xml(&[("dog", t)], &s.domain);
    assert!(xml.contains("<Inverter"), "{xml}");
    assert_eq!(from_btcpp_xml(&xml, &s.domain).unwrap()[0].1, *t);
    let empty = hbt_protocol::Tree::new().snapshot();
    let xml = to_btcpp_xml(&[("dog", &empty)], &s.domain);
    assert!(xml.contains("<AlwaysSuccess name=\"empty\"/>"));
    assert_eq!(from_btcpp_xml(&xml, &s.domain).unwrap()[0].1, empty);
}

#[test]
fn bad_xml_names_the_line() {
    let (scn, _) = cafe_mid_run();
    let d = &scn.domain;
    let xml = "<root BTCPP_format=\"4\">\n  <BehaviorTree ID=\"arm\">\n    <Sequence>\n      <Teleport/>\n    </Sequence>\n  </BehaviorTree>\n</root>\n";
    let e = from_btcpp_xml(xml, d).unwrap_err();
    assert_eq!(e.line, 4, "{e}");
    assert!(e.message.contains("unknown node type <Teleport>"), "{e}");
    let e = from_btcpp_xml(
        "<root BTCPP_format=\"4\"><BehaviorTree ID=\"ghost\"><Sequence/></BehaviorTree></root>",
        d,
    )
    .unwrap_err();
    assert!(
        e.message.contains("names no robot") && e.message.contains("arm, rover"),
        "{e}"
    );
    assert!(from_btcpp_xml("<root BTCPP_format=\"4\"><BehaviorTree", d).is_err());
    // A foreign tree without our names still reads, with fresh ids.
    let t = from_btcpp_xml("<root BTCPP_format=\"4\"><BehaviorTree ID=\"arm\"><Sequence><handempty a1=\"arm\"/></Sequence></BehaviorTree></root>", d).unwrap();
    assert_eq!(t[0].1.children.len(), 1);
}

#[test]
fn dot_and_mermaid_draw_every_node() {
    let (scn, trees) = cafe_mid_run();
    let d = &scn.domain;
    for (name, t) in &trees {
        let dot = to_dot(name, t, d);
        assert!(dot.starts_with("digraph") && dot.trim_end().ends_with('}'));
        assert_eq!(dot.matches(" -> ").count(), t.len() - 1, "one edge per child");
        let mm = to_mermaid(t, d);
        assert!(mm.starts_with("flowchart TD"));
        assert_eq!(mm.matches(" --> ").count(), t.len() - 1);
    }
    assert!(
        to_dot("rover", &trees[1].1, d).contains("#f6c28b"),
        "the delegated subtree is filled"
    );
}

#[test]
fn svg_draws_every_node_as_well_formed_xml() {
    let (scn, trees) = cafe_mid_run();
    let d = &scn.domain;
    for (name, t) in &trees {
        let svg = to_svg(name, t, d);
        assert!(svg.starts_with("<svg") && svg.trim_end().ends_with("</svg>"));
        // A title and one text per node; one connector per child.
        assert_eq!(svg.matches("<text").count(), t.len() + 1);
        assert_eq!(svg.matches("<path").count(), t.len() - 1);
        // Well-formed: an XML reader gets through it.
        let mut r = quick_xml::Reader::from_str(&svg);
        loop {
            match r.read_event() {
                Ok(quick_xml::events::Event::Eof) => break,
                Ok(_) => {}
                Err(e) => panic!("{name}: {e}"),
            }
        }
    }
    assert!(
        to_svg("rover", &trees[1].1, d).contains("#f6c28b"),
        "the delegated subtree is filled"
    );
}

/// 10 000 nested Sequences (a file anyone can write) aborted `hbt tree
/// show` with a stack overflow; deeper than BT.CPP's 256 levels is now an
/// error naming the line, and a deep tree within the limit still reads.
#[test]
fn nesting_beyond_256_levels_is_refused_with_its_line() {
    let (scn, _) = cafe_mid_run();
    let d = &scn.domain;
    let nested = |n: usize| {
        format!(
            "<root BTCPP_format=\"4\">\n<BehaviorTree ID=\"arm\">\n{}<handempty a1=\"arm\"/>{}</BehaviorTree>\n</root>\n",
            "<Sequence>\n".repeat(n),
            "</Sequence>".repeat(n)
        )
    };
    let e = from_btcpp_xml(&nested(10_000), d).unwrap_err();
    assert!(e.message.contains("deeper than 256 levels"), "{e}");
    assert_eq!(e.line, 3 + 256, "the first element past the limit");
    let t = from_btcpp_xml(&nested(200), d).unwrap();
    let mut depth = 0;
    let mut at = &t[0].1;
    while let Some(c) = at.children.first() {
        depth += 1;
        at = c;
    }
    assert_eq!(depth, 200);
}

/// One `<BehaviorTree ID="arm">` around `body`, as a BT.CPP user writes it.
fn arm_tree(body: &str) -> String {
    format!("<root BTCPP_format=\"4\">\n<BehaviorTree ID=\"arm\">\n{body}\n</BehaviorTree>\n</root>\n")
}

#[test]
fn import_refuses_what_hbt_cannot_represent_with_its_line() {
    let (scn, _) = cafe_mid_run();
    let d = &scn.domain;
    let two = "<handempty a1=\"arm\"/><reaches a1=\"arm\" a2=\"counter\"/>";
    let refused = [
        // BT.CPP: one success succeeds, one failure fails; hbt's Parallel
        // of 1 of 2 fails only when both fail.
        (
            format!("<Parallel success_count=\"1\" failure_count=\"1\">\n{two}</Parallel>"),
            "failure_count 1",
        ),
        (
            format!("<Parallel success_count=\"3\">\n{two}</Parallel>"),
            "needs 3 successes but has 2 children",
        ),
        (
            format!("<Parallel success_count=\"x\">\n{two}</Parallel>"),
            "not a whole number",
        ),
        (
            "<Sequence _onSuccess=\"done:=true\">\n<handempty a1=\"arm\"/></Sequence>".into(),
            "`_onSuccess`",
        ),
        (
            "<Sequence>\n<PutOn o=\"bottle\" p=\"counter\" _skipIf=\"busy\"/></Sequence>".into(),
            "`_skipIf`",
        ),
        (
            "<Sequence>\n<PutOn o=\"bottle\" p=\"counter\" speed=\"3\"/></Sequence>".into(),
            "no port `speed` (its ports: o, p, robot)",
        ),
        (
            "<Sequence>\n<handempty a1=\"arm\" a2=\"rover\"/></Sequence>".into(),
            "no port `a2`",
        ),
        (
            "<Sequence>\n<PutOn robot=\"rover\" o=\"bottle\" p=\"counter\"/></Sequence>".into(),
            "<PutOn robot=\"rover\"> in the tree of `arm`",
        ),
        (
            "<Sequence>\n<MoveToNoObject to=\"counter\"/></Sequence>".into(),
            "robot `rover` has it",
        ),
        (
            "<Sequence>\n<ForceSuccess><handempty a1=\"arm\"/></ForceSuccess></Sequence>".into(),
            "BT.CPP's <ForceSuccess> has no hbt counterpart",
        ),
        (
            "<Sequence>\n<Condition ID=\"PutOn\"/></Sequence>".into(),
            "`PutOn` is not a condition",
        ),
        (
            "<Sequence>\n<Action/></Sequence>".into(),
            "<Action> needs an `ID`",
        ),
        (
            "<Sequence>\n<handempty a1=\"arm\"><Sequence/></handempty></Sequence>".into(),
            "is a leaf",
        ),
    ];
    for (body, why) in refused {
        let e = from_btcpp_xml(&arm_tree(&body), d).unwrap_err();
        assert!(e.message.contains(why), "{body}: {e}");
        // The composite's own line when it is at fault, else its child's.
        let line = if body.starts_with("<Parallel") || body.contains("_onSuccess") {
            3
        } else {
            4
        };
        assert_eq!(e.line, line, "the node's line: {body}: {e}");
    }
}

#[test]
fn import_keeps_what_bt_cpp_users_write() {
    let (scn, _) = cafe_mid_run();
    let d = &scn.domain;
    let read = |body: &str| from_btcpp_xml(&arm_tree(body), d).unwrap().remove(0).1;
    // The explicit forms are the short ones.
    let explicit = read(
        "<Sequence>\n<Condition ID=\"handempty\" a1=\"arm\"/><Inverter><Condition ID=\"on\" a1=\"bottle\" a2=\"counter\"/></Inverter><Action ID=\"PutOn\" robot=\"arm\" o=\"bottle\" p=\"counter\"/></Sequence>",
    );
    let short = read(
        "<Sequence>\n<handempty a1=\"arm\"/><Inverter><on a1=\"bottle\" a2=\"counter\"/></Inverter><PutOn o=\"bottle\" p=\"counter\"/></Sequence>",
    );
    let kinds = |t: &Subtree| t.children.iter().map(|c| c.kind.clone()).collect::<Vec<_>>();
    assert_eq!(kinds(&explicit), kinds(&short));
    assert!(matches!(&kinds(&short)[1], NodeKind::Condition(l) if !l.positive));
    assert!(matches!(&kinds(&short)[2], NodeKind::Action(_)));
    let control = read("<Control ID=\"Fallback\">\n<handempty a1=\"arm\"/></Control>");
    assert_eq!(
        (control.kind.clone(), control.children.len()),
        (NodeKind::Fallback, 1)
    );
    // AlwaysSuccess is the empty Sequence, AlwaysFailure the empty
    // Fallback; both export as such and read back the same.
    let t = read("<Fallback>\n<AlwaysFailure/><AlwaysSuccess/></Fallback>");
    assert_eq!(kinds(&t), vec![NodeKind::Fallback, NodeKind::Sequence], "{t:?}");
    assert!(t.children.iter().all(|c| c.children.is_empty()));
    let xml = to_btcpp_xml(&[("arm", &t)], d);
    assert_eq!(from_btcpp_xml(&xml, d).unwrap()[0].1, t);
    // Parallel counts as BT.CPP reads them: -1 is all, the default.
    let two = "<handempty a1=\"arm\"/><reaches a1=\"arm\" a2=\"counter\"/>";
    for (attrs, k) in [
        ("", 2),
        (" success_count=\"-1\" failure_count=\"1\"", 2),
        (" success_count=\"1\" failure_count=\"2\"", 1),
        (" success_count=\"1\" failure_count=\"-1\"", 1),
    ] {
        let t = read(&format!("<Parallel{attrs}>\n{two}</Parallel>"));
        assert_eq!(t.kind, NodeKind::Parallel { success_threshold: k }, "{attrs}");
        let xml = to_btcpp_xml(&[("arm", &t)], d);
        assert_eq!(from_btcpp_xml(&xml, d).unwrap()[0].1, t, "{xml}");
    }
}
