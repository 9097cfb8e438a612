//! A symmetric 3 x 3 matrix in f64, the blocks of the projection's Newton matrices.

use glam::{DMat3, DVec3};

/// A symmetric 3 x 3 matrix.
#[derive(Debug, Clone, Copy, Default)]
pub(super) struct Sym3 {
    pub(super) xx: f64,
    pub(super) yy: f64,
    pub(super) zz: f64,
    pub(super) xy: f64,
    pub(super) xz: f64,
    pub(super) yz: f64,
}

impl Sym3 {
    pub(super) fn iso(a: f64) -> Self {
        Self {
            xx: a,
            yy: a,
            zz: a,
            ..Default::default()
        }
    }

    pub(super) fn from_mat(m: DMat3) -> Self {
        Self {
            xx: m.x_axis.x,
            yy: m.y_axis.y,
            zz: m.z_axis.z,
            xy: 0.5 * (m.y_axis.x + m.x_axis.y),
            xz: 0.5 * (m.z_axis.x + m.x_axis.z),
            yz: 0.5 * (m.z_axis.y + m.y_axis.z),
        }
    }

    /// `self += a I + b n n^T`.
    #[inline(always)]
    pub(super) fn add_iso_rank1(&mut self, a: f64, b: f64, n: DVec3) {
        self.xx += a + b * n.x * n.x;
        self.yy += a + b * n.y * n.y;
        self.zz += a + b * n.z * n.z;
        self.xy += b * n.x * n.y;
        self.xz += b * n.x * n.z;
        self.yz += b * n.y * n.z;
    }

    #[inline(always)]
    pub(super) fn sub(&mut self, o: &Sym3) {
        self.xx -= o.xx;
        self.yy -= o.yy;
        self.zz -= o.zz;
        self.xy -= o.xy;
        self.xz -= o.xz;
        self.yz -= o.yz;
    }

    #[inline(always)]
    pub(super) fn apply(&self, p: DVec3) -> DVec3 {
        DVec3::new(
            self.xx * p.x + self.xy * p.y + self.xz * p.z,
            self.xy * p.x + self.yy * p.y + self.yz * p.z,
            self.xz * p.x + self.yz * p.y + self.zz * p.z,
        )
    }

    /// The inverse (adjugate over determinant) of a positive definite matrix.
    #[inline(always)]
    pub(super) fn inverse(&self) -> Sym3 {
        let c_xx = self.yy * self.zz - self.yz * self.yz;
        let c_xy = self.xz * self.yz - self.xy * self.zz;
        let c_xz = self.xy * self.yz - self.xz * self.yy;
        let det = self.xx * c_xx + self.xy * c_xy + self.xz * c_xz;
        let inv = 1.0 / det;
        Sym3 {
            xx: c_xx * inv,
            yy: (self.xx * self.zz - self.xz * self.xz) * inv,
            zz: (self.xx * self.yy - self.xy * self.xy) * inv,
            xy: c_xy * inv,
            xz: c_xz * inv,
            yz: (self.xy * self.xz - self.xx * self.yz) * inv,
        }
    }

    /// `P self P` with `P = I - n n^T`, given `u = self n` and `nu = n . u`.
    #[inline(always)]
    pub(super) fn project_out(&self, n: DVec3, u: DVec3, nu: f64) -> Sym3 {
        Sym3 {
            xx: self.xx - 2.0 * n.x * u.x + nu * n.x * n.x,
            yy: self.yy - 2.0 * n.y * u.y + nu * n.y * n.y,
            zz: self.zz - 2.0 * n.z * u.z + nu * n.z * n.z,
            xy: self.xy - n.x * u.y - u.x * n.y + nu * n.x * n.y,
            xz: self.xz - n.x * u.z - u.x * n.z + nu * n.x * n.z,
            yz: self.yz - n.y * u.z - u.y * n.z + nu * n.y * n.z,
        }
    }

    #[inline(always)]
    pub(super) fn scaled(&self, f: f64) -> Sym3 {
        Sym3 {
            xx: f * self.xx,
            yy: f * self.yy,
            zz: f * self.zz,
            xy: f * self.xy,
            xz: f * self.xz,
            yz: f * self.yz,
        }
    }

    /// `self += f z z^T`.
    #[inline(always)]
    pub(super) fn add_outer(&mut self, z: DVec3, f: f64) {
        self.add_iso_rank1(0.0, f, z);
    }

    /// `(a I + b n n^T) self (a I + b n n^T)`.
    #[inline(always)]
    pub(super) fn sandwich(&self, a: f64, b: f64, n: DVec3) -> Sym3 {
        let u = self.apply(n);
        let nun = n.dot(u);
        let (aa, ab, bb) = (a * a, a * b, b * b * nun);
        Sym3 {
            xx: aa * self.xx + ab * 2.0 * n.x * u.x + bb * n.x * n.x,
            yy: aa * self.yy + ab * 2.0 * n.y * u.y + bb * n.y * n.y,
            zz: aa * self.zz + ab * 2.0 * n.z * u.z + bb * n.z * n.z,
            xy: aa * self.xy + ab * (n.x * u.y + u.x * n.y) + bb * n.x * n.y,
            xz: aa * self.xz + ab * (n.x * u.z + u.x * n.z) + bb * n.x * n.z,
            yz: aa * self.yz + ab * (n.y * u.z + u.y * n.z) + bb * n.y * n.z,
        }
    }
}
