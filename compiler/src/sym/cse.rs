//! Common-subexpression elimination for emitted code: a straight-line schedule in which every
//! shared non-leaf node is computed once.

use super::{Graph, Id, Node};

/// One step of a schedule.
#[derive(Clone, Debug, PartialEq)]
pub struct Step {
    /// The node computed.
    pub id: Id,
    /// Whether it is bound to a temporary (used more than once) or inlined into its one user.
    pub shared: bool,
}

/// Nodes reachable from the roots in topological order, with sharing marked.
#[derive(Clone, Debug, Default)]
pub struct Schedule {
    /// Interior nodes in evaluation order.
    pub steps: Vec<Step>,
    /// The roots, in the caller's order.
    pub roots: Vec<Id>,
}

/// Plans the evaluation of `roots`: a node used by two or more parents (or by a root and a
/// parent) becomes a temporary; numbers and symbols are always inlined.
pub fn schedule(graph: &Graph, roots: &[Id]) -> Schedule {
    let Some(max) = roots.iter().map(|r| r.0).max() else {
        return Schedule::default();
    };
    let n = max as usize + 1;
    let mut uses = vec![0u32; n];
    let mut reach = vec![false; n];
    for r in roots {
        reach[r.0 as usize] = true;
        uses[r.0 as usize] += 1;
    }
    for i in (0..n).rev() {
        if reach[i] {
            for c in graph.children(Id(i as u32)) {
                reach[c.0 as usize] = true;
                uses[c.0 as usize] += 1;
            }
        }
    }
    let steps = (0..n)
        .filter(|&i| reach[i] && !matches!(graph.node(Id(i as u32)), Node::Num(_) | Node::Var(_)))
        .map(|i| Step {
            id: Id(i as u32),
            shared: uses[i] > 1,
        })
        .collect();
    Schedule {
        steps,
        roots: roots.to_vec(),
    }
}

/// The arithmetic operations evaluating `roots` costs once shared nodes are computed once: a
/// k-term sum or product counts k − 1, a power or call 1. The measure by which codegen chooses
/// between forms of the same function.
pub fn op_count(graph: &Graph, roots: &[Id]) -> usize {
    schedule(graph, roots)
        .steps
        .iter()
        .map(|s| match graph.node(s.id) {
            Node::Add(t) | Node::Mul(t) => t.len() - 1,
            _ => 1,
        })
        .sum()
}
