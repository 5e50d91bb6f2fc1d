#!/usr/bin/env python3
"""Independent symbolic derivation of the WMM reduced dynamics, used as test data.

This script does not share code with the Rust plant crate: it rebuilds the model of
docs/model.md, One wheeled mobile manipulator, from the Lagrangian in full coordinates with
sympy and writes wmm_reference.json next to itself.  Rerun with
`python3 plant/tests/reference/wmm_reference.py`.

Conventions (docs/model.md, One wheeled mobile manipulator):
  q  = [x_c, y_c, phi, th_R, th_L, th_1, th_2]; th_1 relative to the heading, th_2 to link 1.
  zd = [thd_R, thd_L, thd_1, thd_2];  qdot = S(q) zd, S rows 1-3 from thesis (4.11)
       (c = r/(2b)), rows 4-7 the identity.
  Axle centre P0 = C - d u(phi); right/left wheel centre P0 +/- b (sin phi, -cos phi);
  shoulder P_a = C + L_a u(phi); link CMs at L_c1, L_c2 along the links; EE at L_2.
  T = sum over bodies of translational KE of each CM + rotational KE: base I_b*phid^2/2,
      each wheel I_w*thd^2/2 + I_wd*phid^2/2, link 1 I_1*(phid+thd_1)^2/2,
      link 2 I_2*(phid+thd_1+thd_2)^2/2.
  M = Hessian of T in qdot; c = Mdot qdot - dT/dq (checked against Christoffel form).
  H = S^T M S,  h = S^T (M Sdot zd + c(q, S zd)),  J = (dp_EE/dq) S,  Jdot_zd = dJ/dt zd.
  H zdd + h = tau + J^T F (no friction term).  kinetic_energy = T(q, S zd) = zd^T H zd / 2.
Checks: A S = 0 symbolically, A matches the wheel-centre geometry, M symmetric and constant in
qdot, and per case (mpmath, 30 digits, then float()): zd^T h = d/dt(zd^T H zd / 2) at zdd = 0.
"""
import json
import os

import mpmath
import sympy as sp

PNAMES = ["m_w", "i_w", "i_wd", "m_b", "i_b", "r", "b", "d", "l_a",
          "m_1", "m_2", "i_1", "i_2", "l_1", "l_2", "l_c1", "l_c2"]
P = {n: sp.Symbol(n, positive=True) for n in PNAMES}
m_w, i_w, i_wd, m_b, i_b, r, b, d, l_a = (P[n] for n in PNAMES[:9])
m_1, m_2, i_1, i_2, l_1, l_2, l_c1, l_c2 = (P[n] for n in PNAMES[9:])

q = sp.Matrix(sp.symbols("x_c y_c phi th_R th_L th_1 th_2", real=True))
qd = sp.Matrix(sp.symbols("xd_c yd_c phid thd_R thd_L thd_1 thd_2", real=True))
zd = sp.Matrix(sp.symbols("zd_R zd_L zd_1 zd_2", real=True))
x_c, y_c, phi, th_R, th_L, th_1, th_2 = q
xd_c, yd_c, phid, thd_R, thd_L, thd_1, thd_2 = qd


def u(a):
    return sp.Matrix([sp.cos(a), sp.sin(a)])


def vel(p):
    """Time derivative of a position p(q) along qdot."""
    return p.jacobian(q) * qd


# ---- geometry (positions only; velocities come from differentiation) ----
C = sp.Matrix([x_c, y_c])
P0 = C - d * u(phi)
right = sp.Matrix([sp.sin(phi), -sp.cos(phi)])
p_wR, p_wL = P0 + b * right, P0 - b * right
P_a = C + l_a * u(phi)
p_1 = P_a + l_c1 * u(phi + th_1)
p_2 = P_a + l_1 * u(phi + th_1) + l_c2 * u(phi + th_1 + th_2)
p_ee = P_a + l_1 * u(phi + th_1) + l_2 * u(phi + th_1 + th_2)


def trans(m, p):
    v = vel(p)
    return m * (v.T * v)[0] / 2


T = (trans(m_b, C) + i_b * phid**2 / 2
     + trans(m_w, p_wR) + i_w * thd_R**2 / 2 + i_wd * phid**2 / 2
     + trans(m_w, p_wL) + i_w * thd_L**2 / 2 + i_wd * phid**2 / 2
     + trans(m_1, p_1) + i_1 * (phid + thd_1)**2 / 2
     + trans(m_2, p_2) + i_2 * (phid + thd_1 + thd_2)**2 / 2)
T = sp.expand(T)

# ---- mass matrix and Coriolis/centrifugal vector ----
M = sp.hessian(T, list(qd))
assert all(sp.diff(M[i, j], v) == 0 for i in range(7) for j in range(7) for v in qd)
assert sp.expand(T - (qd.T * M * qd)[0] / 2) == 0
Mdot = sum((M.diff(q[k]) * qd[k] for k in range(7)), sp.zeros(7, 7))
c = Mdot * qd - sp.Matrix([T.diff(q[i]) for i in range(7)])
c_chr = sp.Matrix([sum(sp.Rational(1, 2) * (M[i, j].diff(q[k]) + M[i, k].diff(q[j])
                                             - M[j, k].diff(q[i])) * qd[j] * qd[k]
                       for j in range(7) for k in range(7)) for i in range(7)])
assert all(sp.expand(e) == 0 for e in (c - c_chr)), "Lagrange vs Christoffel mismatch"

# ---- constraints and null-space matrix ----
A = sp.Matrix([
    [-sp.sin(phi), sp.cos(phi), -d, 0, 0, 0, 0],            # no lateral slip of the axle
    [-sp.cos(phi), -sp.sin(phi), -b, r, 0, 0, 0],           # r thd_R = v + b phid
    [-sp.cos(phi), -sp.sin(phi), b, 0, r, 0, 0],            # r thd_L = v - b phid
])
# cross-check A against the geometry: lateral axle speed and rolling of each wheel centre
fwd, lat = u(phi), sp.Matrix([-sp.sin(phi), sp.cos(phi)])
A_geo = sp.Matrix([(lat.T * vel(P0))[0], r * thd_R - (fwd.T * vel(p_wR))[0],
                   r * thd_L - (fwd.T * vel(p_wL))[0]])
assert sp.simplify(A_geo - A * qd) == sp.zeros(3, 1), "A does not match the geometry"
cc = r / (2 * b)
S = sp.Matrix([
    [cc * (b * sp.cos(phi) - d * sp.sin(phi)), cc * (b * sp.cos(phi) + d * sp.sin(phi)), 0, 0],
    [cc * (b * sp.sin(phi) + d * sp.cos(phi)), cc * (b * sp.sin(phi) - d * sp.cos(phi)), 0, 0],
    [cc, -cc, 0, 0],
]).col_join(sp.eye(4))
assert sp.simplify(A * S) == sp.zeros(3, 4), "A S != 0"

# ---- reduced quantities ----
qd_z = S * zd
on_z = dict(zip(qd, qd_z))


def ddt_z(expr):
    """Time derivative along qdot = S zd with zd held fixed."""
    return sum((expr.diff(q[k]) * qd_z[k] for k in range(7)), sp.zeros(*expr.shape))


Sdot = ddt_z(S)
H = S.T * M * S
h = S.T * (M * Sdot * zd + c.subs(on_z))
J = p_ee.jacobian(q) * S
Jdot_zd = ddt_z(J) * zd
KE = T.subs(on_z)
power_lhs = (zd.T * h)[0]                      # must equal d/dt(zd^T H zd / 2) at zdd = 0
power_rhs = (zd.T * ddt_z(H) * zd)[0] / 2

DEFAULT = dict(m_w=0.159, i_w=2.00e-4, i_wd=1.00e-4, m_b=17.25, i_b=0.297, r=0.0508,
               b=0.20, d=0.116, l_a=0.100, m_1=2.56, m_2=1.07, i_1=0.148, i_2=0.0228,
               l_1=0.514, l_2=0.362, l_c1=0.514 / 2, l_c2=0.362 / 2)
ALT1 = dict(m_w=0.25, i_w=3.5e-4, i_wd=0.6e-4, m_b=12.0, i_b=0.45, r=0.08, b=0.31,
            d=0.07, l_a=0.17, m_1=1.6, m_2=1.9, i_1=0.09, i_2=0.04, l_1=0.8, l_2=0.25,
            l_c1=0.31, l_c2=0.16)
ALT2 = dict(m_w=0.1, i_w=1.2e-4, i_wd=1.8e-4, m_b=30.0, i_b=0.2, r=0.035, b=0.14,
            d=0.2, l_a=0.06, m_1=4.5, m_2=0.6, i_1=0.25, i_2=0.015, l_1=0.35, l_2=0.6,
            l_c1=0.1, l_c2=0.42)
CASES = [
    (DEFAULT, [0, 0, 0, 0, 0, 0, 0], [1.0, -0.5, 2.0, -1.5]),
    (DEFAULT, [0.3, -0.2, 0.7, 0.4, -1.3, -1.1, 0.9], [1.5, 2.5, -0.8, 1.2]),
    (DEFAULT, [-1.2, 2.5, -2.1, 10.0, 3.0, 0.5, -2.0], [-3.0, 0.5, 1.7, 2.2]),
    (DEFAULT, [0.5, 0.5, 3.0, 0.0, 0.0, 2.4, 1.3], [2.0, 2.0, 0.6, -0.9]),
    (DEFAULT, [2.0, -3.0, -0.4, -5.0, 7.0, -2.7, -0.3], [-1.0, 1.0, -2.5, 0.5]),
    (DEFAULT, [0.1, 0.2, 1.5, 0.0, 0.0, 0.0, 3.0], [0.7, -2.2, 3.0, -2.8]),
    (ALT1, [0.8, -1.4, 0.7, 2.0, -2.0, -1.1, 0.9], [1.2, -0.6, 0.9, -2.1]),
    (ALT2, [-0.6, 0.9, -1.3, 0.3, 0.6, 1.9, -2.4], [2.7, 1.1, -1.6, 0.5]),
]


ARGS = [P[n] for n in PNAMES] + list(q) + list(zd)
NUM = {name: sp.lambdify(ARGS, e, modules="mpmath") for name, e in dict(
    H=H, h=h, J=J, Jdot_zd=Jdot_zd, ee=p_ee, KE=sp.Matrix([KE]),
    power=sp.Matrix([power_lhs - power_rhs]), AS=A * qd_z).items()}


def evaluate(params, qv, zv):
    mpmath.mp.dps = 30
    args = [mpmath.mpf(float(v)) for v in [params[n] for n in PNAMES] + list(qv) + list(zv)]
    R = {k: f(*args) for k, f in NUM.items()}

    def fl(m):
        return [[float(m[i, j]) for j in range(m.cols)] for i in range(m.rows)]

    Hn, hn, ke = fl(R["H"]), [x[0] for x in fl(R["h"])], float(R["KE"][0])
    # self-checks at 30 digits: symmetry, KE = zd^T H zd / 2, power identity, A S zd = 0
    assert all(abs(Hn[i][j] - Hn[j][i]) < 1e-14 for i in range(4) for j in range(4))
    zH = sum(zv[i] * Hn[i][j] * zv[j] for i in range(4) for j in range(4)) / 2
    assert abs(ke - zH) < 1e-12 * max(1.0, abs(zH))
    assert abs(R["power"][0]) < 1e-20
    assert all(abs(e) < 1e-25 for e in R["AS"])
    return {"params": {n: float(params[n]) for n in PNAMES},
            "q": [float(v) for v in qv], "zd": [float(v) for v in zv],
            "H": Hn, "h": hn, "J": fl(R["J"]), "Jdot_zd": [x[0] for x in fl(R["Jdot_zd"])],
            "ee": [x[0] for x in fl(R["ee"])], "kinetic_energy": ke}


def main():
    cases = [evaluate(*cs) for cs in CASES]
    out = os.path.join(os.path.dirname(os.path.abspath(__file__)), "wmm_reference.json")
    with open(out, "w") as f:
        f.write('{"cases": [\n' + ",\n".join(json.dumps(cs) for cs in cases) + "\n]}\n")
    print(f"wrote {len(cases)} cases to {out}")
    print("case 0 (q = 0): H =", cases[0]["H"], "\n h =", cases[0]["h"])


if __name__ == "__main__":
    main()
