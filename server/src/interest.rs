//! Interest management: which kites a snapshot refreshes for whom, and in how much detail.
//!
//! Clients are put in *interest groups*: every version-1 client in one group that sees every
//! kite at full detail each snapshot; a version-2 client by the cell of its viewpoint (its
//! `view`'s eye, else its own kite, else the room's centre) and, for a pilot, its own kite. A
//! group keeps the state it has shown ([`Shown`]: for every kite the quantized record it last
//! refreshed), and a priority accumulator per kite (the Tribes networking model, Gaffer on
//! Games' "state synchronization"). Each snapshot a group refreshes
//!
//! 1. the pilot's own kite and the [`InterestConfig::near_kites`] nearest to the cell's centre
//!    (30 Hz at the default rates);
//! 2. every kite on its *floor slot*: kite `id` on snapshots `n` with
//!    `(n + id) % floor_every == 0` (5 Hz at the default rates), the same slots in every group,
//!    so the groups' shown states share these records and a client moving between groups gets a
//!    small delta; `n` is the room's snapshot number (counted from the room's first snapshot,
//!    and published with each state to the edges), so a group's refreshes are a function of
//!    the room's states from the group's first snapshot on, whichever process makes them;
//! 3. then the kites of highest accumulated priority (which grows faster the nearer a kite is),
//!    while the estimated bytes stay within [`InterestConfig::budget_bytes`]; a refreshed kite's
//!    accumulator goes back to 0.
//!
//! The own kite and the [`InterestConfig::detail_kites`] nearest are refreshed with their line's
//! inner points and their tails; every other kite in the coarse form (pose, line length,
//! tension, hand and line end). A kite that is not refreshed keeps its last record: the client
//! keeps its last state (payload version 2, `protocol::delta`). The room encodes a group's
//! shown state once per baseline and shares the bytes with every client of the group.

use std::collections::{HashMap, VecDeque};
use std::sync::{Arc, Mutex};

use glam::Vec3;
use kitefest_protocol::quant::{QuantKite, QuantRanges};
use kitefest_protocol::{KiteId, Tick};

/// How a group chooses its refreshes; the defaults fit 200 kites in 256 kbit/s at 30 snapshots/s.
#[derive(Debug, Clone)]
pub struct InterestConfig {
    /// Kites nearest to a group's centre refreshed every snapshot (besides a pilot's own).
    pub near_kites: usize,
    /// Of those, the nearest sent with inner line points and tails (besides a pilot's own).
    pub detail_kites: usize,
    /// Every kite is refreshed at least every this many snapshots (6 at 30/s: 5 Hz).
    pub floor_every: u64,
    /// Estimated payload bytes a snapshot may fill, the priority refreshes topping up the
    /// mandatory ones: 256 kbit/s at 30 snapshots/s is 1067 bytes per snapshot, of which the
    /// message around the payload takes about 40.
    pub budget_bytes: usize,
    /// Side of the cells viewpoints are quantized into, m: clients in one cell share a group.
    pub cell_m: f32,
    /// Shown states a group keeps as baselines (a client is coded against the last snapshot
    /// queued to it; one that lost more than this many gets a keyframe).
    pub history: usize,
}

impl Default for InterestConfig {
    fn default() -> Self {
        InterestConfig {
            near_kites: 16,
            detail_kites: 3,
            floor_every: 6,
            budget_bytes: 900,
            cell_m: 16.0,
            history: 16,
        }
    }
}

/// Estimated bytes of a coarse and of a detailed kite record in a delta (the 200-kite
/// festival at 30 snapshots/s: the mandatory refreshes come to about 750 bytes a snapshot,
/// `interest_tests`).
const COARSE_RECORD_BYTES: usize = 14;
const DETAIL_RECORD_BYTES: usize = 60;

/// A group's key: clients with the same key share their snapshots' payloads.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum GroupKey {
    /// Version-1 clients: every kite, full detail, every snapshot.
    Everything,
    /// Version-2 clients whose viewpoint is in `cell`, with their own kite if pilots.
    View { cell: [i32; 3], own: Option<KiteId> },
}

pub type GroupId = u32;

/// What a group has shown: per kite (ascending id) the record it last refreshed.
pub type Shown = Arc<Vec<Arc<QuantKite>>>;

/// One snapshot tick's quantized kites in both forms, in ascending id order; the records are
/// shared by every group that refreshes the kite this tick.
pub struct TickKites {
    pub full: Vec<Arc<QuantKite>>,
    pub coarse: Vec<Arc<QuantKite>>,
    pub positions: Vec<Vec3>,
}

impl TickKites {
    pub fn new(kites: Vec<QuantKite>, ranges: &QuantRanges) -> Self {
        let positions = kite_positions(&kites, ranges);
        Self::with_positions(kites, positions)
    }

    /// From the kites and their positions as [`kite_positions`] gives them.
    pub fn with_positions(kites: Vec<QuantKite>, positions: Vec<Vec3>) -> Self {
        let coarse = kites.iter().map(|k| Arc::new(k.coarse())).collect();
        TickKites {
            full: kites.into_iter().map(Arc::new).collect(),
            coarse,
            positions,
        }
    }
}

/// The kites' positions as their quantized records give them (the same on a room and on an
/// edge, which sees only the records).
pub fn kite_positions(kites: &[QuantKite], ranges: &QuantRanges) -> Vec<Vec3> {
    kites
        .iter()
        .map(|k| {
            let w = |i: usize| k.words.get(i).copied().unwrap_or(0) as f32;
            Vec3::from(ranges.position_min) + Vec3::new(w(0), w(1), w(2)) * ranges.position_step_m
        })
        .collect()
}

struct Group {
    key: GroupKey,
    centre: Vec3,
    /// Priority accumulated since the last refresh, per kite of `shown`'s last state.
    acc: Vec<f32>,
    history: VecDeque<(Tick, Shown)>,
    used_at: Tick,
}

/// Every interest group of a room, as the room thread sees them: which group each key is, and
/// when it was last used. The groups' shown states ([`GroupStates`]) are made by whoever runs a
/// snapshot's encoding (the room's encoder thread), from this directory's choices, in tick
/// order: the room thread only picks each client's group.
pub struct Interest {
    cfg: InterestConfig,
    ids: HashMap<GroupKey, (GroupId, Tick)>,
    next_id: GroupId,
    states: Arc<Mutex<GroupStates>>,
}

/// The groups' shown states and priority accumulators, made each snapshot by
/// [`GroupStates::update`] for the groups the snapshot uses.
pub struct GroupStates {
    cfg: InterestConfig,
    groups: HashMap<GroupId, Group>,
    /// Work space of [`refresh`], kept between groups and snapshots (no allocation per group).
    scratch: Scratch,
}

#[derive(Default)]
struct Scratch {
    dist: Vec<f32>,
    order: Vec<usize>,
    refresh: Vec<bool>,
    detail: Vec<bool>,
    candidates: Vec<usize>,
}

/// The centre of a viewpoint cell.
fn cell_centre(cell: [i32; 3], cell_m: f32) -> Vec3 {
    (glam::IVec3::from(cell).as_vec3() + 0.5) * cell_m
}

/// Snapshots a group is kept unused before it is forgotten (by the directory and the states
/// alike, on the same rule, so that both forget it on the same snapshot).
fn keep_after(cfg: &InterestConfig, tick: Tick) -> Tick {
    tick.saturating_sub(2 * cfg.history as u64 * 4)
}

impl Interest {
    pub fn new(cfg: InterestConfig) -> Self {
        Interest {
            states: Arc::new(Mutex::new(GroupStates {
                cfg: cfg.clone(),
                groups: HashMap::new(),
                scratch: Scratch::default(),
            })),
            cfg,
            ids: HashMap::new(),
            next_id: 1,
        }
    }

    pub fn config(&self) -> &InterestConfig {
        &self.cfg
    }

    /// The cell of a viewpoint.
    pub fn cell(&self, p: Vec3) -> [i32; 3] {
        (p / self.cfg.cell_m).floor().as_ivec3().to_array()
    }

    /// Whether `p` is still close enough to `cell` to stay in it (a client keeps its group
    /// until its viewpoint is a quarter cell outside, so a camera on a boundary does not
    /// switch groups back and forth).
    pub fn near_cell(&self, p: Vec3, cell: [i32; 3]) -> bool {
        let centre = cell_centre(cell, self.cfg.cell_m);
        ((p - centre).abs() / self.cfg.cell_m).max_element() < 0.75
    }

    /// The group of `key`, made on first use.
    pub fn group(&mut self, key: GroupKey) -> GroupId {
        if let Some(&(id, _)) = self.ids.get(&key) {
            return id;
        }
        let id = self.next_id;
        self.next_id += 1;
        self.ids.insert(key, (id, 0));
        id
    }

    /// Number of groups (for metrics and tests).
    pub fn group_count(&self) -> usize {
        self.ids.len()
    }

    /// Marks the groups of `used` (sorted by id) used at `tick` and forgets those unused for
    /// long, as [`GroupStates::update`] of the same snapshot will.
    pub fn mark_used(&mut self, tick: Tick, used: &[(GroupId, GroupKey)]) {
        for (_, key) in used {
            if let Some(e) = self.ids.get_mut(key) {
                e.1 = tick;
            }
        }
        let keep_after = keep_after(&self.cfg, tick);
        self.ids.retain(|_, (_, used_at)| *used_at >= keep_after);
    }

    /// The groups' states, shared with the encodings that make them.
    pub fn states(&self) -> Arc<Mutex<GroupStates>> {
        self.states.clone()
    }
}

impl GroupStates {
    /// The state group `id` showed at `tick`, if still kept.
    pub fn shown(&self, id: GroupId, tick: Tick) -> Option<&Shown> {
        let g = self.groups.get(&id)?;
        g.history
            .iter()
            .rev()
            .find(|(t, _)| *t == tick)
            .map(|(_, s)| s)
    }

    /// Makes the shown state of tick `tick`, the room's snapshot number `n` (its floor slots),
    /// for every group in `used` (made on first use); groups unused for long are dropped.
    pub fn update(&mut self, tick: Tick, n: u64, kites: &TickKites, used: &[(GroupId, GroupKey)]) {
        for &(id, key) in used {
            let cell_m = self.cfg.cell_m;
            let g = self.groups.entry(id).or_insert_with(|| Group {
                key,
                centre: match key {
                    GroupKey::Everything => Vec3::ZERO,
                    GroupKey::View { cell, .. } => cell_centre(cell, cell_m),
                },
                acc: Vec::new(),
                history: VecDeque::new(),
                used_at: 0,
            });
            if g.used_at == tick && g.history.back().is_some_and(|(t, _)| *t == tick) {
                continue;
            }
            g.used_at = tick;
            let shown = match g.key {
                GroupKey::Everything => Arc::new(kites.full.clone()),
                GroupKey::View { own, .. } => {
                    refresh(&self.cfg, &mut self.scratch, g, own, n, kites)
                }
            };
            g.history.push_back((tick, shown));
            while g.history.len() > self.cfg.history {
                g.history.pop_front();
            }
        }
        let keep_after = keep_after(&self.cfg, tick);
        self.groups.retain(|_, g| g.used_at >= keep_after);
    }
}

/// A view group's refreshes of one snapshot (see the module doc), from its last shown state.
fn refresh(
    cfg: &InterestConfig,
    scratch: &mut Scratch,
    g: &mut Group,
    own: Option<KiteId>,
    n: u64,
    kites: &TickKites,
) -> Shown {
    let count = kites.full.len();
    let prev: Option<Shown> = g.history.back().map(|(_, s)| s.clone());
    // Previous records and accumulators aligned with this tick's kites (ids ascending in both).
    let mut held: Vec<Option<&Arc<QuantKite>>> = vec![None; count];
    let mut acc = vec![0.0f32; count];
    if let Some(prev) = &prev {
        let same_kites =
            prev.len() == count && prev.iter().zip(&kites.full).all(|(p, k)| p.id == k.id);
        if same_kites {
            // The common case: no kite came or went since the last snapshot.
            for (i, p) in prev.iter().enumerate() {
                held[i] = Some(p);
            }
            acc[..g.acc.len().min(count)].copy_from_slice(&g.acc[..g.acc.len().min(count)]);
        } else {
            let mut j = 0;
            for (i, k) in kites.full.iter().enumerate() {
                while j < prev.len() && prev[j].id < k.id {
                    j += 1;
                }
                if j < prev.len() && prev[j].id == k.id {
                    held[i] = Some(&prev[j]);
                    acc[i] = g.acc.get(j).copied().unwrap_or(0.0);
                }
            }
        }
    }
    let Scratch {
        dist,
        order,
        refresh,
        detail,
        candidates,
    } = scratch;
    dist.clear();
    dist.extend(kites.positions.iter().map(|p| p.distance(g.centre)));
    order.clear();
    order.extend(0..count);
    let near = cfg.near_kites.min(count);
    if near > 0 && near < count {
        order.select_nth_unstable_by(near - 1, |&a, &b| dist[a].total_cmp(&dist[b]));
    }
    order[..near].sort_by(|&a, &b| dist[a].total_cmp(&dist[b]));
    refresh.clear();
    refresh.resize(count, false);
    detail.clear();
    detail.resize(count, false);
    for (rank, &i) in order[..near].iter().enumerate() {
        refresh[i] = true;
        detail[i] = rank < cfg.detail_kites;
    }
    let mut spent = 0usize;
    for i in 0..count {
        let k = &kites.full[i];
        if own == Some(k.id) {
            refresh[i] = true;
            detail[i] = true;
        }
        // New kites at once; every kite on its floor slot.
        if held[i].is_none() || (n + k.id as u64).is_multiple_of(cfg.floor_every.max(1)) {
            refresh[i] = true;
        }
        // Nearer kites gain priority faster: 1 at the centre, 1/2 at 25 m, 1/5 at 100 m.
        acc[i] += 1.0 / (1.0 + dist[i] / 25.0);
    }
    for i in 0..count {
        if refresh[i] {
            spent += if detail[i] {
                DETAIL_RECORD_BYTES
            } else {
                COARSE_RECORD_BYTES
            };
        }
    }
    // What the budget leaves goes to the highest accumulated priorities.
    let room_for = cfg.budget_bytes.saturating_sub(spent) / COARSE_RECORD_BYTES;
    if room_for > 0 {
        candidates.clear();
        candidates.extend((0..count).filter(|&i| !refresh[i]));
        let take = room_for.min(candidates.len());
        if take > 0 && take < candidates.len() {
            candidates.select_nth_unstable_by(take - 1, |&a, &b| acc[b].total_cmp(&acc[a]));
        }
        for &i in &candidates[..take] {
            refresh[i] = true;
        }
    }
    let mut shown = Vec::with_capacity(count);
    for i in 0..count {
        if refresh[i] {
            acc[i] = 0.0;
            shown.push(if detail[i] {
                kites.full[i].clone()
            } else {
                kites.coarse[i].clone()
            });
        } else {
            shown.push(Arc::clone(held[i].expect("a kite not refreshed is held")));
        }
    }
    g.acc = acc;
    Arc::new(shown)
}
