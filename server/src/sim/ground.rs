//! The ground, y = 0, as a contact for every node that can reach it: line nodes, tail nodes and
//! the kite's sail (its sensors). A node found below the ground at the end of its step is put
//! back on it, and its move along the ground in that step is held back by Coulomb friction in
//! position form (Müller et al. 2007, "Position Based Dynamics", and Macklin et al. 2014,
//! "Unified Particle Physics for Real-Time Applications", 6.1): a tangential move shorter than
//! `GRASS_FRICTION` times the depth it was pushed up by is undone (static friction), a longer one
//! is shortened by that much (kinetic). Velocities derived from the positions then carry the
//! contact: the node stops falling and slows on the grass. Position-based lines take the contact
//! with friction on their predicted positions, before their constraints are projected, and only
//! [`lift`] after: friction acts on what gravity, wind and inertia moved, never against the
//! line's inextensibility.

use glam::Vec3;

/// Height of the ground, m.
pub const GROUND_Y_M: f32 = 0.0;

/// Coulomb friction coefficient of a line, ribbon or sail on grass. Measured coefficients of
/// textiles and cords on grass and turf lie between about 0.35 and 0.6 (sports-turf friction
/// studies); 0.5 is taken.
pub const GRASS_FRICTION: f32 = 0.5;

/// Puts `x` back on the ground at height `ground_y` if it ended its step below it, with friction
/// against its move from `x_prev` (where it was at the start of the step). Returns whether it
/// touched. `None`: no ground (a test rig hung in the air, see [`crate::sim::line::LineEnv`]).
#[inline]
pub fn contact(x: &mut Vec3, x_prev: Vec3, ground_y: Option<f32>) -> bool {
    let Some(ground_y) = ground_y else {
        return false;
    };
    if x.y >= ground_y {
        return false;
    }
    let depth = ground_y - x.y;
    x.y = ground_y;
    let dx = x.x - x_prev.x;
    let dz = x.z - x_prev.z;
    let along = (dx * dx + dz * dz).sqrt();
    let hold = GRASS_FRICTION * depth;
    if along <= hold {
        x.x = x_prev.x;
        x.z = x_prev.z;
    } else {
        let keep = 1.0 - hold / along;
        x.x = x_prev.x + dx * keep;
        x.z = x_prev.z + dz * keep;
    }
    true
}

/// Puts `x` on the ground if it is below it, straight up, without friction. For the end of a
/// constraint solve that ran after [`contact`]: the solve may have pulled a node on the ground a
/// little below it, and holding that pull back by friction would undo the line's own
/// constraints (a line lying on the grass, held at its nodes, would be stretched by its hand).
#[inline]
pub fn lift(x: &mut Vec3, ground_y: Option<f32>) -> bool {
    match ground_y {
        Some(g) if x.y < g => {
            x.y = g;
            true
        }
        _ => false,
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    const G: Option<f32> = Some(GROUND_Y_M);

    #[test]
    fn a_node_below_the_ground_is_put_on_it_with_friction() {
        // falling straight: back on the ground, nothing else changes
        let mut x = Vec3::new(1.0, -0.1, 2.0);
        assert!(contact(&mut x, Vec3::new(1.0, 0.3, 2.0), G));
        assert_eq!(x, Vec3::new(1.0, 0.0, 2.0));
        // a small slide against a deep push: held (static friction)
        let mut x = Vec3::new(1.02, -0.1, 2.0);
        contact(&mut x, Vec3::new(1.0, 0.0, 2.0), G);
        assert_eq!(x, Vec3::new(1.0, 0.0, 2.0));
        // a long slide: shortened by mu times the depth
        let mut x = Vec3::new(2.0, -0.1, 2.0);
        contact(&mut x, Vec3::new(1.0, 0.0, 2.0), G);
        assert!((x.x - (2.0 - GRASS_FRICTION * 0.1)).abs() < 1e-6 && x.y == 0.0 && x.z == 2.0);
        // above the ground: untouched
        let mut x = Vec3::new(2.0, 0.5, 2.0);
        assert!(!contact(&mut x, Vec3::ZERO, G));
        assert_eq!(x, Vec3::new(2.0, 0.5, 2.0));
        // no ground: untouched however low
        let mut x = Vec3::new(2.0, -5.0, 2.0);
        assert!(!contact(&mut x, Vec3::ZERO, None));
        assert!(!lift(&mut x, None));
        assert_eq!(x, Vec3::new(2.0, -5.0, 2.0));
        // lift: straight up, no friction
        assert!(lift(&mut x, G));
        assert_eq!(x, Vec3::new(2.0, 0.0, 2.0));
    }
}
