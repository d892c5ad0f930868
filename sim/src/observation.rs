//! Per-robot sight, as [`Visibility`] describes it.

use hbt_protocol::scenario::Visibility;
use hbt_protocol::{Atom, AtomSet, Domain, ObjId, RobotIdx};

/// Which objects `robot` can see in `state`.
pub fn visible_objects(domain: &Domain, vis: &Visibility, state: &AtomSet, robot: RobotIdx) -> Vec<bool> {
    let n = domain.objects.len();
    if vis.is_full() {
        return vec![true; n];
    }
    // Edges of the "where is it" graph: (container, content).
    let mut edges: Vec<(ObjId, ObjId)> = Vec::new();
    let mut located_somewhere = vec![false; n];
    for a in state.iter() {
        if vis.located.contains(&a.pred) {
            edges.push((a.args[1], a.args[0]));
            located_somewhere[a.args[0].0 as usize] = true;
        } else if vis.carried.contains(&a.pred) {
            edges.push((a.args[0], a.args[1]));
            located_somewhere[a.args[1].0 as usize] = true;
        }
    }
    let me = domain.robots[robot.index()].object;
    let mut seen = vec![false; n];
    seen[me.0 as usize] = true;
    match vis.room {
        Some(room) => {
            // The rooms of the places the robot is located at, those rooms, their places.
            let places: Vec<ObjId> = edges.iter().filter(|(_, c)| *c == me).map(|(p, _)| *p).collect();
            let rooms: Vec<ObjId> = state
                .iter()
                .filter(|a| a.pred == room && places.contains(&a.args[0]))
                .map(|a| a.args[1])
                .collect();
            for r in &rooms {
                seen[r.0 as usize] = true;
            }
            for a in state
                .iter()
                .filter(|a| a.pred == room && rooms.contains(&a.args[1]))
            {
                seen[a.args[0].0 as usize] = true;
            }
        }
        None => {
            for (i, s) in seen.iter_mut().enumerate() {
                *s |= !located_somewhere[i];
            }
        }
    }
    let closed = |o: ObjId| vis.closed.is_some_and(|c| state.contains(&Atom::new(c, &[o])));
    // Spread along the edges until nothing changes (at most n rounds).
    for _ in 0..n {
        let mut changed = false;
        for &(holder, content) in &edges {
            if seen[holder.0 as usize] && !seen[content.0 as usize] && !closed(holder) {
                seen[content.0 as usize] = true;
                changed = true;
            }
        }
        if !changed {
            break;
        }
    }
    seen
}
