//! Strain limiting of Chain Shape Matching (thesis section 4.3, Fig. 4.4): every segment longer
//! than `(1 + max_strain) l0` is brought back to its limit, by one of two methods a scene picks
//! ([`StrainLimiting`](super::StrainLimiting)):
//! - [`direct`] (the default): one mass-weighted projection of the whole line, Newton on its KKT
//!   conditions with an augmented-Lagrangian fall-back;
//! - [`sweep`]: the thesis' sweeps along the line (Fig. 4.4), also the fall-back of a step whose
//!   projection fails.

use super::{BodyLink, Line, LineEnd};

pub mod direct;
pub mod sweep;

#[cfg(test)]
pub(crate) fn node_kinds(line: &Line, links: &[BodyLink]) -> Vec<NodeKind> {
    let mut kinds = Vec::new();
    node_kinds_into(line, links, &mut kinds);
    kinds
}

pub(crate) fn node_kinds_into(line: &Line, links: &[BodyLink], kinds: &mut Vec<NodeKind>) {
    let n = line.positions.len();
    kinds.clear();
    kinds.resize(n, NodeKind::Free);
    if let LineEnd::Fixed { .. } = line.end {
        kinds[n - 1] = NodeKind::Fixed;
    }
    for (k, l) in links.iter().enumerate() {
        kinds[l.node] = NodeKind::Body(k);
    }
    kinds[0] = NodeKind::Hand;
}

/// How a node moves during a step.
#[derive(Debug, Clone, Copy, PartialEq)]
pub(crate) enum NodeKind {
    /// The hand: kinematic.
    Hand,
    /// A line node moved by the solver.
    Free,
    /// Pinned at a point.
    Fixed,
    /// Carries the body of `links[k]`.
    Body(usize),
}
