//! The thesis' strain limiting by sweeps (Fig. 4.4): a stretched segment's far node is pulled back
//! along the segment, from the hand towards the far end; with an anchored far end, sweeps from
//! both ends alternate.

use super::NodeKind;
use crate::sim::line::{BodyLink, Line};

/// Sweeps of strain limiting (hand to end, then end to hand) when a fixed end or a body inside
/// the line holds it from the far side too; the last sweep always runs from the hand.
const ANCHORED_SWEEPS: usize = 4;

/// The thesis' strain limiting (Fig. 4.4) by sweeps over segments `0..last`.
pub(crate) fn sweep_strain_limit(
    line: &mut Line,
    kinds: &[NodeKind],
    links: &mut [BodyLink],
    last: usize,
) {
    // Fig. 4.4's single sweep from the hand moves only the far node of each segment, so nothing
    // beyond the hand ever pulls the line: with a kite on the end the line hangs from the hand
    // as if free and the kite is yanked about by its end (measured: 2900 N reported for a 30 N
    // pull). A kite or a fixed point holds the line from the far side too, so then sweeps from
    // both ends alternate; the last one runs from the hand.
    let anchored = kinds.iter().enumerate().any(|(i, k)| match k {
        NodeKind::Fixed => true,
        NodeKind::Body(_) => i <= last,
        _ => false,
    });
    let sweeps = if anchored { ANCHORED_SWEEPS } else { 0 };
    for _ in 0..sweeps {
        strain_limit(line, kinds, links, last, true);
        strain_limit(line, kinds, links, last, false);
    }
    strain_limit(line, kinds, links, last, true);
}

/// One sweep of strain limiting (thesis Fig. 4.4) over segments `0..last` (exclusive of
/// `last`), from the hand (`forward`) or from the far end. A segment longer than
/// `(1 + max_strain) l0` is shortened along itself: between two line nodes the whole correction
/// goes to the node away from where the sweep started (its other node was just limited, the
/// "propagation direction" of Fig. 4.4); the hand and a fixed end never move; a body shares the
/// correction with a line node by inverse mass (generalised, [`BodyLink::inv_mass_along`]) and
/// takes all of it from a line node behind the sweep. A body's share is added to its
/// `positional_impulse`.
pub(crate) fn strain_limit(
    line: &mut Line,
    kinds: &[NodeKind],
    links: &mut [BodyLink],
    last: usize,
    forward: bool,
) {
    let max_strain = line.params.csm.max_strain.max(0.0);
    for k in 0..last {
        let s = if forward { k } else { last - 1 - k };
        let (a, b) = (s, s + 1);
        let d = line.positions[b] - line.positions[a];
        let len = d.length();
        let l_max = (1.0 + max_strain) * line.rest_lengths[s];
        if len <= l_max || len <= 0.0 {
            continue;
        }
        let nrm = d / len;
        // the node the sweep came from holds still unless it is a body
        let (behind, ahead) = if forward { (a, b) } else { (b, a) };
        let w = |i: usize, is_behind: bool| -> f32 {
            match kinds[i] {
                NodeKind::Hand | NodeKind::Fixed => 0.0,
                NodeKind::Body(k) => links[k].inv_mass_along(nrm),
                NodeKind::Free => {
                    if is_behind {
                        0.0
                    } else {
                        1.0 / line.masses[i]
                    }
                }
            }
        };
        let w_behind = w(behind, true);
        let w_ahead = w(ahead, false);
        let w_sum = if forward {
            (w_behind, w_ahead)
        } else {
            (w_ahead, w_behind)
        };
        let (wa, wb) = w_sum;
        let denom = wa + wb;
        if denom <= 0.0 {
            continue;
        }
        // impulse magnitude, kg m: node a moves +wa p along nrm, node b moves -wb p
        let p = (len - l_max) / denom;
        line.positions[a] += wa * p * nrm;
        line.positions[b] -= wb * p * nrm;
        if let NodeKind::Body(k) = kinds[a] {
            links[k].positional_impulse += p * nrm;
        }
        if let NodeKind::Body(k) = kinds[b] {
            links[k].positional_impulse -= p * nrm;
        }
    }
}
