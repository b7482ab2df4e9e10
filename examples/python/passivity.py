"""A numpy port of flexjoint's built-in law (28), the modified (static) passivity-based
law of Brogliato, Ortega & Lozano (1995), for the default arm arm2 (models/arm2.urdf):

    q2d = q1d + K⁻¹u_R (with its first two time derivatives),
    s2 = q̃̇2 + Λ2 q̃2,  q̈2r = q̈2d − Λ2 q̃̇2,
    u = J q̈2r + K (q2d − q1d) − B2 s2,

u_R = D(q1) q̈1r + C(q1, q̇1) q̇1r + g(q1) − B1 s1 being the Slotine–Li torque (9). The
derivatives u̇_R, ü_R are evaluated along the flexible-joint flow, with the link
acceleration and jerk from the model, on second-order time jets (no measurement is
differentiated). K, J, the gains and gravity come from the handshake; the link
parameters are arm2's (a planar two-link arm, closed-form D, C, g).

    flexjoint run --controller 'external:python3 examples/python/passivity.py'
"""

import os
import sys

import numpy as np

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
import flexjoint_client  # noqa: E402

# arm2.urdf: uniform rods, inertia about the centre of mass.
M1, L1, LC1, I1 = 1.0, 0.4, 0.2, 1.0 * 0.4**2 / 12.0
M2, LC2, I2 = 0.5, 0.15, 0.5 * 0.3**2 / 12.0


class Jet:
    """A value with its first two time derivatives (f, ḟ, f̈), entries numpy arrays."""

    __array_ufunc__ = None  # numpy array * Jet calls Jet.__rmul__

    def __init__(self, f, df=0.0, ddf=0.0):
        f = np.asarray(f, float)
        self.c = (f, np.zeros_like(f) + df, np.zeros_like(f) + ddf)

    def __add__(self, o):
        o = lift(o)
        return Jet(*(a + b for a, b in zip(self.c, o.c)))

    __radd__ = __add__

    def __neg__(self):
        return Jet(*(-a for a in self.c))

    def __sub__(self, o):
        return self + (-lift(o))

    def __rsub__(self, o):
        return lift(o) - self

    def __mul__(self, o):
        (a, da, dda), (b, db, ddb) = self.c, lift(o).c
        return Jet(a * b, da * b + a * db, dda * b + 2.0 * da * db + a * ddb)

    __rmul__ = __mul__

    def __getitem__(self, i):
        return Jet(*(a[i] for a in self.c))


def lift(x):
    return x if isinstance(x, Jet) else Jet(x)


def sin(x):
    f, df, ddf = x.c
    return Jet(np.sin(f), np.cos(f) * df, np.cos(f) * ddf - np.sin(f) * df * df)


def cos(x):
    f, df, ddf = x.c
    return Jet(np.cos(f), -np.sin(f) * df, -np.sin(f) * ddf - np.cos(f) * df * df)


def stack(a, b):
    return Jet(*(np.array([x, y]) for x, y in zip(a.c, b.c)))


def slotine_li(q, v, w, a, gravity):
    """D(q) a + C(q, v) w + g(q) with the Christoffel C, on jets (q, v, w, a: 2-jets)."""
    c2, s2 = cos(q[1]), sin(q[1])
    d11 = I1 + I2 + M1 * LC1**2 + M2 * (L1**2 + LC2**2 + 2.0 * L1 * LC2 * c2)
    d12 = I2 + M2 * (LC2**2 + L1 * LC2 * c2)
    d22 = I2 + M2 * LC2**2
    h = -M2 * L1 * LC2 * s2
    gx, gy = gravity[0], gravity[1]
    s1, c1 = sin(q[0]), cos(q[0])
    s12, c12 = sin(q[0] + q[1]), cos(q[0] + q[1])
    g1 = -M1 * LC1 * (gy * c1 - gx * s1) - M2 * (gy * (L1 * c1 + LC2 * c12) - gx * (L1 * s1 + LC2 * s12))
    g2 = -M2 * LC2 * (gy * c12 - gx * s12)
    t1 = d11 * a[0] + d12 * a[1] + h * (v[1] * w[0] + (v[0] + v[1]) * w[1]) + g1
    t2 = d12 * a[0] + d22 * a[1] - h * v[0] * w[0] + g2
    return stack(t1, t2)


def mass_matrix(q):
    c2 = np.cos(q[1])
    d11 = I1 + I2 + M1 * LC1**2 + M2 * (L1**2 + LC2**2 + 2.0 * L1 * LC2 * c2)
    d12 = I2 + M2 * (LC2**2 + L1 * LC2 * c2)
    d22 = I2 + M2 * LC2**2
    return np.array([[d11, d12], [d12, d22]])


def make_law(model):
    if model.joints != 2:
        raise ValueError(f"this port of (28) is for arm2 (2 joints), not {model.joints}")
    k, j = np.array(model.stiffness), np.array(model.rotor_inertia)
    lam1, b1 = np.array(model.lambda1), np.array(model.b1)
    lam2, b2 = np.array(model.lambda2), np.array(model.b2)
    gravity = model.gravity
    zero = np.zeros(2)

    def law(r):
        q1, dq1, q2, dq2 = (np.array(v) for v in (r.q1, r.dq1, r.q2, r.dq2))
        d = [np.array(v) for v in r.reference]
        # Link acceleration and jerk along the flow of (1).
        dmat = mass_matrix(q1)
        spring = k * (q2 - q1)
        bias = slotine_li(Jet(q1), Jet(dq1), Jet(dq1), Jet(zero), gravity).c[0]
        a1 = np.linalg.solve(dmat, spring - bias)
        rate = slotine_li(Jet(q1, dq1), Jet(dq1, a1), Jet(dq1, a1), Jet(a1), gravity).c[1]
        j1 = np.linalg.solve(dmat, k * (dq2 - dq1) - rate)
        # The rigid part (7), (9) on second-order time jets.
        e = Jet(q1, dq1, a1) - Jet(d[0], d[1], d[2])
        de = Jet(dq1, a1, j1) - Jet(d[1], d[2], d[3])
        dq1r = Jet(d[1], d[2], d[3]) - lam1 * e
        ddq1r = Jet(d[2], d[3], d[4]) - lam1 * de
        s1 = de + lam1 * e
        u_r = slotine_li(Jet(q1, dq1, a1), Jet(dq1, a1, j1), dq1r, ddq1r, gravity) - b1 * s1
        # (28).
        q2d = [d[i] + u_r.c[i] / k for i in range(3)]
        e2, de2 = q2 - q2d[0], dq2 - q2d[1]
        s2 = de2 + lam2 * e2
        ddq2r = q2d[2] - lam2 * de2
        return j * ddq2r + u_r.c[0] - b2 * s2

    return law


if __name__ == "__main__":
    flexjoint_client.serve(make_law)
