//! Recursive rigid-body algorithms over the chain, written once and generic over the
//! scalar (Featherstone, *Rigid Body Dynamics Algorithms*, 2008; Luh, Walker & Paul 1980),
//! in the vector form with every quantity in its own link's frame:
//!
//! - forward kinematics: sin q_i and cos q_i, from which the rotation R_i(q_i) of each
//!   link frame in its parent's is applied, once per evaluation ([`Pose`]), shared by
//!   every pass below;
//! - the recursive Newton–Euler algorithm (RNEA): τ = D(q) a + C(q, v) v + g(q);
//! - the Slotine–Li term D(q) a + C(q, v) w + g(q) with the Christoffel-consistent C, by
//!   polarisation of the RNEA's quadratic part (see [`Chain::slotine_li_torque`]);
//! - the composite-rigid-body algorithm (CRBA) for D(q);
//! - the potential V(q), and forward dynamics by CRBA + LDLᵀ.
//!
//! Over `f64` they give the plant; over num-dual's dual numbers seeded along the flow they
//! give its time jets (Taylor mode), with no partial derivative of D ever formed. The
//! Jacobian-based D(q) and ∂D/∂q of [`super::chain`] remain as the test oracle.

use nalgebra::{Matrix3, SMatrix, SVector, Vector3};
use num_dual::{Dual2_64, Dual64};

use super::chain::{Chain, Link, cross3};
use crate::scalar::Real;

/// How the joint turns its link: about a coordinate axis (as most URDF joints do, with
/// 4 products per rotated vector instead of 9), or about any unit axis.
#[derive(Clone, Copy, Debug, PartialEq)]
enum Axis {
    /// About ±e_k: the plane (i, j) = (k + 1, k + 2) mod 3 turns, the sign folded into
    /// the angle.
    Aligned(usize, usize, f64),
    /// About a unit axis a: Rot(a, q) v = c v + s a × v + (1 − c)(a·v) a.
    Unaligned(Vector3<f64>),
}

/// The constants of link i that the recursions read, precomputed from its [`Link`].
///
/// The rotation of link i's frame in its parent's is R(q) = E Rot(a, q), E the joint
/// origin's rotation; the recursions apply it to vectors without forming it, from
/// (sin q, cos q) (Featherstone's joint models, Pinocchio's aligned revolute joints).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Body {
    /// E, or `None` when it is the identity.
    origin: Option<Matrix3<f64>>,
    turn: Axis,
    /// Position of the joint frame in the parent frame, m.
    translation: Vector3<f64>,
    /// Unit joint axis, the same in the joint frame and in the link frame.
    axis: Vector3<f64>,
    mass: f64,
    /// First moment m c about the link-frame origin, kg·m.
    first_moment: Vector3<f64>,
    /// Rotational inertia about the link-frame origin, kg·m².
    inertia: Matrix3<f64>,
}

impl Body {
    /// The constants of `link`.
    pub fn new(link: &Link) -> Body {
        let a = link.axis.normalize();
        let aligned = (0..3).find(|&k| a[k].abs() == 1.0);
        let c = link.com;
        Body {
            origin: (link.origin_rotation != Matrix3::identity()).then_some(link.origin_rotation),
            turn: match aligned {
                Some(k) => Axis::Aligned((k + 1) % 3, (k + 2) % 3, a[k]),
                None => Axis::Unaligned(a),
            },
            translation: link.origin_translation,
            axis: a,
            mass: link.mass,
            first_moment: c * link.mass,
            inertia: link.inertia
                + (Matrix3::identity() * c.norm_squared() - c * c.transpose()) * link.mass,
        }
    }

    /// Rot(a, q) v from (s, c) = (sin q, cos q); Rot(a, q)ᵀ v with (−s, c).
    fn turn<T: Real>(&self, s: T, c: T, v: &Vector3<T>) -> Vector3<T> {
        match self.turn {
            Axis::Aligned(i, j, sign) => {
                let s = s * sign;
                let mut out = *v;
                out[i] = c * v[i] - s * v[j];
                out[j] = s * v[i] + c * v[j];
                out
            }
            Axis::Unaligned(a) => {
                let along = dot_const(&a, v) * (T::one() - c);
                let across = cross_const(v, &a);
                Vector3::from_fn(|i, _| c * v[i] - s * across[i] + along * a[i])
            }
        }
    }

    /// R v: a vector of link i's frame in its parent's.
    fn in_parent<T: Real>(&self, s: T, c: T, v: &Vector3<T>) -> Vector3<T> {
        let turned = self.turn(s, c, v);
        match &self.origin {
            Some(e) => apply(e, &turned),
            None => turned,
        }
    }

    /// Rᵀ v: a vector of the parent's frame in link i's.
    fn in_link<T: Real>(&self, s: T, c: T, v: &Vector3<T>) -> Vector3<T> {
        match &self.origin {
            Some(e) => self.turn(-s, c, &apply(&e.transpose(), v)),
            None => self.turn(-s, c, v),
        }
    }
}

/// The forward kinematics every recursion shares: (sin q_i, cos q_i) of each joint, from
/// which the rotation R_i(q_i) of link i's frame in its parent's is applied.
#[derive(Clone, Copy, Debug)]
pub struct Pose<T: Real, const N: usize> {
    sin: [T; N],
    cos: [T; N],
}

impl<const N: usize> Pose<f64, N> {
    /// The pose along q(t) with q̇ = `dq`, as first-order jets: sin(q + ε q̇) = s + ε c q̇.
    pub fn along(&self, dq: &SVector<f64, N>) -> Pose<Dual64, N> {
        Pose {
            sin: std::array::from_fn(|i| Dual64::new(self.sin[i], self.cos[i] * dq[i])),
            cos: std::array::from_fn(|i| Dual64::new(self.cos[i], -self.sin[i] * dq[i])),
        }
    }

    /// The pose along q(t) with q̇ = `dq`, q̈ = `ddq`, as second-order jets (value, d/dt,
    /// d²/dt²): d²/dt² sin q = c q̈ − s q̇², d²/dt² cos q = −s q̈ − c q̇².
    pub fn along2(&self, dq: &SVector<f64, N>, ddq: &SVector<f64, N>) -> Pose<Dual2_64, N> {
        let (s, c) = (&self.sin, &self.cos);
        Pose {
            sin: std::array::from_fn(|i| {
                Dual2_64::new(s[i], c[i] * dq[i], c[i] * ddq[i] - s[i] * dq[i] * dq[i])
            }),
            cos: std::array::from_fn(|i| {
                Dual2_64::new(c[i], -s[i] * dq[i], -s[i] * ddq[i] - c[i] * dq[i] * dq[i])
            }),
        }
    }
}

/// A v for a constant matrix.
fn apply<T: Real>(a: &Matrix3<f64>, v: &Vector3<T>) -> Vector3<T> {
    Vector3::from_fn(|i, _| v.x * a[(i, 0)] + v.y * a[(i, 1)] + v.z * a[(i, 2)])
}

/// v × c for a constant c.
fn cross_const<T: Real>(v: &Vector3<T>, c: &Vector3<f64>) -> Vector3<T> {
    Vector3::new(
        v.y * c.z - v.z * c.y,
        v.z * c.x - v.x * c.z,
        v.x * c.y - v.y * c.x,
    )
}

/// a v for a constant vector a.
fn scale<T: Real>(a: &Vector3<f64>, v: T) -> Vector3<T> {
    Vector3::new(v * a.x, v * a.y, v * a.z)
}

fn dot_const<T: Real>(a: &Vector3<f64>, v: &Vector3<T>) -> T {
    v.x * a.x + v.y * a.y + v.z * a.z
}

/// A constant vector in any scalar.
fn lift3<T: Real>(v: &Vector3<f64>) -> Vector3<T> {
    v.map(T::from)
}

impl<const N: usize> Chain<N> {
    /// Forward kinematics: the joints' sines and cosines at q.
    pub fn pose<T: Real>(&self, q: &SVector<T, N>) -> Pose<T, N> {
        let sin_cos: [(T, T); N] = std::array::from_fn(|i| q[i].sin_cos());
        Pose {
            sin: sin_cos.map(|(s, _)| s),
            cos: sin_cos.map(|(_, c)| c),
        }
    }

    /// Recursive Newton–Euler: the joint torques τ = D(q) a + C(q, v) v + g(q) (with
    /// `gravity`; without it the g(q) term is left out), at the configuration of `pose`.
    ///
    /// Outward pass, link i from its parent p (frame-i coordinates, R = R_i, t = the
    /// joint origin in p): ω_i = Rᵀω_p + a_i v_i, ω̇_i = Rᵀω̇_p + a_i a_i + Rᵀω_p × a_i v_i,
    /// α_i = Rᵀ(α_p + ω̇_p × t + ω_p × (ω_p × t)) with α_base = −gravity; the body's
    /// force f_i = m α_i + ω̇_i × h + ω_i × (ω_i × h) and moment about its origin
    /// n_i = I ω̇_i + ω_i × I ω_i + h × α_i (h = m c, I about the origin). Inward pass:
    /// F_i = f_i + R_c F_c, N_i = n_i + R_c N_c + t_c × R_c F_c, τ_i = a_iᵀ N_i.
    pub fn rnea<T: Real>(
        &self,
        pose: &Pose<T, N>,
        v: &SVector<T, N>,
        a: &SVector<T, N>,
        gravity: bool,
    ) -> SVector<T, N> {
        let bodies = self.bodies();
        let mut omega = Vector3::<T>::zeros();
        let mut domega = Vector3::<T>::zeros();
        let mut alpha: Vector3<T> = if gravity {
            lift3(&-self.gravity())
        } else {
            Vector3::zeros()
        };
        let mut force = [Vector3::<T>::zeros(); N];
        let mut moment = [Vector3::<T>::zeros(); N];
        for i in 0..N {
            let b = &bodies[i];
            let (sin, cos) = (pose.sin[i], pose.cos[i]);
            let t = &b.translation;
            let origin = if i == 0 {
                alpha
            } else {
                alpha + cross_const(&domega, t) + cross3(&omega, &cross_const(&omega, t))
            };
            let parent = b.in_link(sin, cos, &omega);
            let spin = scale(&b.axis, v[i]);
            omega = parent + spin;
            domega = b.in_link(sin, cos, &domega) + scale(&b.axis, a[i]) + cross3(&parent, &spin);
            alpha = b.in_link(sin, cos, &origin);
            let h = &b.first_moment;
            let omega_h = cross_const(&omega, h);
            force[i] = alpha * T::from(b.mass) + cross_const(&domega, h) + cross3(&omega, &omega_h);
            let i_omega = apply(&b.inertia, &omega);
            moment[i] = apply(&b.inertia, &domega)
                + cross3(&omega, &i_omega)
                + cross_const(&alpha, h) * T::from(-1.0);
        }
        let mut tau = SVector::<T, N>::zeros();
        for i in (0..N).rev() {
            tau[i] = dot_const(&bodies[i].axis, &moment[i]);
            if i > 0 {
                let (b, sin, cos) = (&bodies[i], pose.sin[i], pose.cos[i]);
                let f = b.in_parent(sin, cos, &force[i]);
                let n = b.in_parent(sin, cos, &moment[i])
                    + cross_const(&f, &b.translation) * T::from(-1.0);
                force[i - 1] += f;
                moment[i - 1] += n;
            }
        }
        tau
    }

    /// D(q) a + C(q, v) w + g(q), the Slotine–Li term of (9), with the C of the
    /// Christoffel symbols (the one for which Ḋ − 2C is skew), without forming them.
    ///
    /// C(q, v) w is, for that C, a symmetric bilinear form B(v, w) whose quadratic form is
    /// the RNEA's velocity term Q(v) = C(q, v) v. By polarisation,
    /// B(v, w) = ¼ [Q(v + w) − Q(v − w)], and Q is quadratic, so
    /// D a + B(v, w) + g = RNEA(q, (v + w)/2, a) − RNEA₀(q, (v − w)/2, 0): two passes
    /// over one forward kinematics (RNEA₀ without gravity).
    pub fn slotine_li_torque<T: Real>(
        &self,
        pose: &Pose<T, N>,
        v: &SVector<T, N>,
        w: &SVector<T, N>,
        a: &SVector<T, N>,
    ) -> SVector<T, N> {
        let half = T::from(0.5);
        let mean = (v + w).map(|x| x * half);
        let difference = (v - w).map(|x| x * half);
        self.rnea(pose, &mean, a, true) - self.rnea(pose, &difference, &SVector::zeros(), false)
    }

    /// The gravity torque g(q) = ∂V/∂q.
    pub fn gravity_torque<T: Real>(&self, pose: &Pose<T, N>) -> SVector<T, N> {
        let zero = SVector::zeros();
        self.rnea(pose, &zero, &zero, true)
    }

    /// The composite-rigid-body algorithm: the link inertia matrix D(q).
    ///
    /// Inward, the composite body of links i..n has mass M_i, first moment h_i and inertia
    /// I_i about link i's origin; a child's are moved into the parent's frame by
    /// h ← R h_c + M_c t, I ← R I_c Rᵀ + [R h_c]ᵀ[t] + [t]ᵀ[R h_c] + M_c [t]ᵀ[t].
    /// Column i: the composite body accelerated about a_i at unit rate carries the force
    /// a_i × h_i and the moment I_i a_i; D_ji is that moment, carried inwards to joint j,
    /// projected on a_j.
    pub fn mass_matrix_crba<T: Real>(&self, pose: &Pose<T, N>) -> SMatrix<T, N, N> {
        let bodies = self.bodies();
        let mut mass = [T::zero(); N];
        let mut moment = [Vector3::<T>::zeros(); N];
        let mut inertia = [Matrix3::<T>::zeros(); N];
        for i in (0..N).rev() {
            let b = &bodies[i];
            mass[i] += T::from(b.mass);
            moment[i] += lift3(&b.first_moment);
            inertia[i] += b.inertia.map(T::from);
            if i > 0 {
                let (sin, cos, t) = (pose.sin[i], pose.cos[i], &b.translation);
                let (m, h) = (mass[i], b.in_parent(sin, cos, &moment[i]));
                // R I Rᵀ: R applied to the columns of I, then to the rows of the result
                // (I is symmetric).
                let ri = Matrix3::from_columns(&std::array::from_fn::<_, 3, _>(|l| {
                    b.in_parent(sin, cos, &inertia[i].column(l).into_owned())
                }));
                let rir = Matrix3::from_columns(&std::array::from_fn::<_, 3, _>(|k| {
                    b.in_parent(sin, cos, &ri.row(k).transpose())
                }));
                let hp = dot_const(t, &h) * T::from(2.0);
                let tt = t.norm_squared();
                let shifted = Matrix3::from_fn(|k, l| {
                    let diagonal = if k == l { hp + m * tt } else { T::zero() };
                    rir[(k, l)] + diagonal - h[l] * t[k] - h[k] * t[l] - m * (t[k] * t[l])
                });
                mass[i - 1] += m;
                moment[i - 1] += h + scale(t, m);
                inertia[i - 1] += shifted;
            }
        }
        let mut d = SMatrix::<T, N, N>::zeros();
        for i in 0..N {
            let axis = &bodies[i].axis;
            let mut f = cross3(&lift3(axis), &moment[i]);
            let mut n = apply_generic(&inertia[i], axis);
            d[(i, i)] = dot_const(axis, &n);
            for j in (0..i).rev() {
                let (b, sin, cos) = (&bodies[j + 1], pose.sin[j + 1], pose.cos[j + 1]);
                f = b.in_parent(sin, cos, &f);
                n = b.in_parent(sin, cos, &n) + cross_const(&f, &b.translation) * T::from(-1.0);
                let dji = dot_const(&bodies[j].axis, &n);
                d[(j, i)] = dji;
                d[(i, j)] = dji;
            }
        }
        d
    }

    /// The gravitational potential V(q) = −Σ_i m_i gᵀc_i(q), J.
    ///
    /// With g_i the gravity in link i's frame (g_i = R_iᵀ g_{i−1}) and s_i = gᵀo_i the
    /// potential per unit mass of link i's origin (s_i = s_{i−1} + g_{i−1}ᵀ t_i),
    /// V = −Σ_i (m_i s_i + g_iᵀ h_i).
    pub fn potential_energy<T: Real>(&self, pose: &Pose<T, N>) -> T {
        let mut g: Vector3<T> = lift3(&self.gravity());
        let mut height = T::zero();
        let mut v = T::zero();
        for (i, b) in self.bodies().iter().enumerate() {
            height += dot_const(&b.translation, &g);
            g = b.in_link(pose.sin[i], pose.cos[i], &g);
            v -= height * b.mass + dot_const(&b.first_moment, &g);
        }
        v
    }
}

/// A v for a matrix of any scalar and a constant vector.
fn apply_generic<T: Real>(a: &Matrix3<T>, v: &Vector3<f64>) -> Vector3<T> {
    Vector3::from_fn(|i, _| a[(i, 0)] * v.x + a[(i, 1)] * v.y + a[(i, 2)] * v.z)
}
