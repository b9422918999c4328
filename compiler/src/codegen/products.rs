//! Shared sub-products. The graph keeps every product flat (a·b·c·d is one node), so two
//! products that have a·b in common would each multiply it out again: in the fused EKF
//! prediction of the rotary pendulum, factors such as L_r·cos α·m_p·l_p recur in dozens of
//! products. Before a block is emitted, the pair of factors that occurs in the most products is
//! bound once and replaces the pair wherever it occurs, greedily, until no pair occurs twice
//! (the classical greedy pairing for common multiplications). Only the grouping of the
//! multiplications changes, never what is multiplied.

use std::cmp::Reverse;
use std::collections::BinaryHeap;

use crate::sym::{FastMap, Graph, Id, Node};

/// A factor of a rewritten product: a node of the graph, or one of the bound pairs.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, PartialOrd, Ord)]
pub enum Factor {
    /// A graph node.
    Node(Id),
    /// The k-th pair of [`Pairing::pairs`].
    Pair(u32),
}

/// The pairs to bind and the products rewritten over them.
#[derive(Clone, Debug, Default)]
pub struct Pairing {
    /// Pair k multiplies these two factors (each a node or an earlier pair).
    pub pairs: Vec<(Factor, Factor)>,
    /// The products that use a pair: their factors, in emission order (the coefficient and the
    /// factors that take part in no pairing first, as in the node).
    pub products: FastMap<Id, Vec<Factor>>,
}

type Key = (Factor, Factor);

fn key(a: Factor, b: Factor) -> Key {
    (a.min(b), a.max(b))
}

/// Every pair of distinct entries of `list`.
fn pairs_of(list: &[Factor]) -> impl Iterator<Item = Key> + '_ {
    list.iter()
        .enumerate()
        .flat_map(move |(i, &a)| list[i + 1..].iter().map(move |&b| key(a, b)))
}

/// At most this many factors of one product take part in the pairing (the others are
/// multiplied in as they are): every pairing step recounts an affected product's pairs, so a
/// product of L factors costs L² per step, and a product of 60 nested-`sin` derivatives would
/// otherwise cost minutes and gigabytes.
const MAX_PAIRED_FACTORS: usize = 16;

/// At most this many candidate pairs are counted over a block; products past it are emitted
/// without pairing (the work stays linear in the block's size).
const MAX_CANDIDATE_PAIRS: usize = 4_000_000;

/// Per product, the factors that take part in the pairing and those multiplied in as they are
/// (beyond [`MAX_PAIRED_FACTORS`], or every one once [`MAX_CANDIDATE_PAIRS`] are counted).
fn candidate_lists(
    graph: &Graph,
    muls: &[Id],
    pairable: &dyn Fn(Id) -> bool,
) -> (Vec<Vec<Factor>>, Vec<Vec<Factor>>) {
    let (mut lists, mut held) = (
        Vec::with_capacity(muls.len()),
        Vec::with_capacity(muls.len()),
    );
    let mut candidates = 0usize;
    for &m in muls {
        let mut list: Vec<Factor> = match graph.node(m) {
            Node::Mul(fs) => fs
                .iter()
                .filter(|&&f| pairable(f))
                .map(|&f| Factor::Node(f))
                .collect(),
            _ => Vec::new(),
        };
        let take = if candidates > MAX_CANDIDATE_PAIRS {
            0
        } else {
            list.len().min(MAX_PAIRED_FACTORS)
        };
        held.push(list.split_off(take));
        candidates += list.len() * list.len();
        lists.push(list);
    }
    (lists, held)
}

/// The greedy pairing over the products `muls`; `pairable` says which factors may be grouped
/// (the emitter keeps numbers and reciprocals apart). Deterministic: ties go to the smallest
/// pair. Bounded: see [`MAX_PAIRED_FACTORS`] and [`MAX_CANDIDATE_PAIRS`].
pub fn pair(graph: &Graph, muls: &[Id], pairable: &dyn Fn(Id) -> bool) -> Pairing {
    let (mut lists, held) = candidate_lists(graph, muls, pairable);
    let mut count: FastMap<Key, u32> = FastMap::default();
    let mut occurs: FastMap<Key, Vec<usize>> = FastMap::default();
    for (i, list) in lists.iter().enumerate() {
        for k in pairs_of(list) {
            *count.entry(k).or_default() += 1;
            occurs.entry(k).or_default().push(i);
        }
    }
    let mut heap: BinaryHeap<(u32, Reverse<Key>)> = count
        .iter()
        .filter(|(_, &c)| c >= 2)
        .map(|(&k, &c)| (c, Reverse(k)))
        .collect();
    let mut out = Pairing::default();
    let mut touched = vec![false; muls.len()];
    while let Some((c, Reverse(k))) = heap.pop() {
        if count.get(&k) != Some(&c) {
            continue; // stale
        }
        let new = Factor::Pair(out.pairs.len() as u32);
        out.pairs.push(k);
        for i in occurs.remove(&k).unwrap_or_default() {
            let list = &mut lists[i];
            let (Some(a), Some(b)) = (
                list.iter().position(|&f| f == k.0),
                list.iter().position(|&f| f == k.1),
            ) else {
                continue; // an earlier pair took one of them
            };
            for p in pairs_of(list) {
                if let Some(n) = count.get_mut(&p) {
                    *n -= 1;
                }
            }
            list.remove(a.max(b));
            list.remove(a.min(b));
            list.push(new);
            for p in pairs_of(list) {
                let n = count.entry(p).or_default();
                *n += 1;
                occurs.entry(p).or_default().push(i);
                if *n >= 2 {
                    heap.push((*n, Reverse(p)));
                }
            }
            touched[i] = true;
        }
        count.remove(&k);
    }
    for (i, &m) in muls.iter().enumerate() {
        if !touched[i] {
            continue;
        }
        let Node::Mul(fs) = graph.node(m) else {
            continue;
        };
        let mut factors: Vec<Factor> = fs
            .iter()
            .filter(|&&f| !pairable(f))
            .map(|&f| Factor::Node(f))
            .collect();
        factors.extend(held[i].iter().copied());
        factors.extend(lists[i].iter().copied());
        out.products.insert(m, factors);
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::sym::Var;

    /// The factors a rewritten factor stands for.
    fn expand(p: &Pairing, f: Factor, out: &mut Vec<Id>) {
        match f {
            Factor::Node(id) => out.push(id),
            Factor::Pair(k) => {
                let (a, b) = p.pairs[k as usize];
                expand(p, a, out);
                expand(p, b, out);
            }
        }
    }

    #[test]
    fn the_most_frequent_pair_is_bound_once_and_nothing_is_lost() {
        let mut g = Graph::new();
        let v: Vec<Id> = (0..5).map(|i| g.var(Var::State(i))).collect();
        let two = g.num(2.0);
        // a·b occurs in all three products, a·b·c in two; d and e once each.
        let muls = vec![
            g.mul(&[two, v[0], v[1], v[2]]),
            g.mul(&[v[0], v[1], v[2], v[3]]),
            g.mul(&[v[0], v[1], v[4]]),
        ];
        let p = pair(&g, &muls, &|f| g.as_num(f).is_none());
        // Two multiplications saved: (a·b) and ((a·b)·c), each bound once.
        assert_eq!(p.pairs.len(), 2, "{:?}", p.pairs);
        for &m in &muls {
            let Node::Mul(fs) = g.node(m) else {
                unreachable!()
            };
            let mut got = Vec::new();
            for &f in &p.products[&m] {
                expand(&p, f, &mut got);
            }
            let mut want = fs.to_vec();
            got.sort_unstable();
            want.sort_unstable();
            assert_eq!(got, want, "the same factors, regrouped");
        }
        // The coefficient stays first, outside any pair.
        assert_eq!(p.products[&muls[0]][0], Factor::Node(two));
        // Deterministic.
        let again = pair(&g, &muls, &|f| g.as_num(f).is_none());
        assert_eq!(again.pairs, p.pairs);
    }

    /// Products of many factors (60 nested-`sin` derivatives) are paired in bounded work,
    /// and every factor is still multiplied exactly once.
    #[test]
    fn long_products_are_paired_in_bounded_work() {
        let mut g = Graph::new();
        let v: Vec<Id> = (0..200).map(|i| g.var(Var::State(i))).collect();
        let muls: Vec<Id> = (0..200)
            .map(|k| {
                let fs: Vec<Id> = (0..120).map(|j| v[(k + j) % 200]).collect();
                g.mul(&fs)
            })
            .collect();
        let p = pair(&g, &muls, &|_| true);
        for &m in &muls {
            let Node::Mul(fs) = g.node(m) else {
                unreachable!()
            };
            let mut got = Vec::new();
            for &f in p.products.get(&m).map_or(&Vec::new(), |v| v).iter() {
                expand(&p, f, &mut got);
            }
            if got.is_empty() {
                continue; // not rewritten: emitted as the node is
            }
            let mut want = fs.to_vec();
            got.sort_unstable();
            want.sort_unstable();
            assert_eq!(got, want);
        }
    }

    #[test]
    fn a_pair_that_occurs_once_is_left_alone() {
        let mut g = Graph::new();
        let v: Vec<Id> = (0..4).map(|i| g.var(Var::State(i))).collect();
        let muls = vec![g.mul(&[v[0], v[1]]), g.mul(&[v[2], v[3]])];
        let p = pair(&g, &muls, &|_| true);
        assert!(p.pairs.is_empty() && p.products.is_empty());
    }
}
