//! Names a tree exported as BehaviorTree.CPP XML cannot carry: hbt writes
//! each action and condition as an element named after it, with its
//! parameters as attributes beside `name` (the node's id) and `robot`, so an
//! action named like one of BT.CPP's own nodes, or a parameter named `name`,
//! `robot`, `ID` or `_...` (BT.CPP's reserved ports), gives a file BT.CPP
//! refuses or that is not even well-formed XML (`name` twice). They are
//! refused where the robot file declares them.

/// BT.CPP 4's built-in node IDs, and hbt's own control node.
const RESERVED_NODES: &[&str] = &[
    "AlwaysFailure",
    "AlwaysSuccess",
    "Script",
    "ScriptCondition",
    "SetBlackboard",
    "UnsetBlackboard",
    "Sleep",
    "WasEntryUpdated",
    "SkipUnlessUpdated",
    "Sequence",
    "SequenceWithMemory",
    "ReactiveSequence",
    "Fallback",
    "ReactiveFallback",
    "Parallel",
    "ParallelAll",
    "IfThenElse",
    "WhileDoElse",
    "Switch2",
    "Switch3",
    "Switch4",
    "Switch5",
    "Switch6",
    "Inverter",
    "ForceSuccess",
    "ForceFailure",
    "KeepRunningUntilFailure",
    "Repeat",
    "RetryUntilSuccessful",
    "Timeout",
    "Delay",
    "RunOnce",
    "Precondition",
    "LoopInt",
    "LoopBool",
    "LoopDouble",
    "LoopString",
    "SubTree",
    "BehaviorTree",
    "TreeNodesModel",
    "root",
    "WaitFor",
];

/// Whether `name` is one of BT.CPP 4's built-in nodes (or hbt's WaitFor):
/// the importer names such a node as BT.CPP's when hbt has no counterpart.
pub fn is_btcpp_node(name: &str) -> bool {
    RESERVED_NODES.contains(&name)
}

/// Why an action or predicate may not be called `name`, if it may not.
pub(crate) fn node_name_refused(name: &str) -> Option<String> {
    RESERVED_NODES.contains(&name).then(|| {
        format!("`{name}` is the name of a BehaviorTree.CPP node: an exported tree would not load; rename it")
    })
}

/// Why a robot may not be called `name` (its tree is exported as
/// `<BehaviorTree ID="name">`, beside BT.CPP's nodes and `main_tree_to_execute`'s `Root`).
pub(crate) fn tree_name_refused(name: &str) -> Option<String> {
    (RESERVED_NODES.contains(&name) || name == "Root").then(|| {
        format!("a robot cannot be called `{name}`: its exported tree would clash with BehaviorTree.CPP's own names; rename it")
    })
}

/// Why an action's parameter may not be called `?name`, if it may not.
pub(crate) fn port_name_refused(name: &str) -> Option<String> {
    if ["name", "robot", "ID"].contains(&name) {
        return Some(format!(
            "a parameter cannot be called `?{name}`: the exported tree's node has a `{name}` attribute of its own; rename it"
        ));
    }
    name.starts_with('_').then(|| {
        format!("a parameter cannot be called `?{name}`: BehaviorTree.CPP reserves ports that begin with `_`")
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn builtins_and_reserved_ports_are_named() {
        assert!(
            node_name_refused("Sleep")
                .unwrap()
                .contains("BehaviorTree.CPP node")
        );
        assert!(node_name_refused("Grab").is_none());
        assert!(port_name_refused("name").is_some() && port_name_refused("robot").is_some());
        assert!(port_name_refused("_p").unwrap().contains("reserves"));
        assert!(port_name_refused("o").is_none());
        assert!(tree_name_refused("Root").is_some() && tree_name_refused("Sequence").is_some());
        assert!(tree_name_refused("rover").is_none());
    }
}
