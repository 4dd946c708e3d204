"""Independent physics oracle for the Tendril plant FMU (MODELS.md sec. 4a).

Nothing here is taken from the FMU sources or from the series helpers / bias formula of MODELS.md:

* The tip position is written in closed form, p(theta) = s*[theta_x*C(u), theta_y*C(u), S(u)], u = |theta|^2,
  with C(u) = (1 - cos sqrt(u))/u and S(u) = sin(sqrt(u))/sqrt(u).  C and S are entire functions of u.
* C, S are sympy Functions whose derivatives d^k/du^k are again sympy Functions, so sympy differentiates the
  Lagrangian exactly.  Numerically they are evaluated either from the closed form (differentiated by sympy) or,
  for u < U_SERIES, from a sympy Taylor series in u (no cancellation at u -> 0).  The switch point (|theta| = 1)
  deliberately differs from the FMU's (|theta| = 0.5).
* The equations of motion come from the Euler-Lagrange equations of a point mass at xi*p(xi*theta) (xi = 1: the tip;
  xi < 1: the rod's Gauss points), per unit mass:  M_pt(theta) theta_dd + b_pt(theta, theta_d) = generalized forces,
  with M_pt = d^2 T/d theta_d^2 and b_pt = (d^2 L/d theta_d d theta) theta_d - dL/d theta (T = |v|^2/2, V = -g.x).
* Non-conservative generalized forces: R sum_i T_i u_i - K_b theta - B theta_d + J_tip^T F (K_b theta is the
  gradient of the elastic potential K_b |theta|^2 / 2).
* Integration: own fixed-step RK4, the communication step cut at the force pulse's onset and end (the forcing's
  kinks/jumps in time) and each piece into equal substeps of at most `substep`; plus a scipy solve_ivp (DOP853)
  reference for smooth cases, against which the RK4 is checked.
"""
from __future__ import annotations

import functools
import math
from dataclasses import dataclass, field, replace

import numpy as np
import sympy as sp

ALPHAS = (0.0, 2.0 * math.pi / 3.0, 4.0 * math.pi / 3.0)
U_DIRS = tuple((math.cos(a), math.sin(a)) for a in ALPHAS)
U_SERIES = 1.0          # use the Taylor series for u = |theta|^2 < 1
N_SERIES = 16           # terms of the series in u (error at u = 1 far below 1e-20)
N_DERIV = 3             # d^k/du^k, k = 0..3 available


# --------------------------------------------------------------------------------------------------------------
# C(u), S(u) and their u-derivatives as sympy functions with numeric implementations
# --------------------------------------------------------------------------------------------------------------
_u = sp.Symbol("u", positive=True)
_CLOSED = {
    "C": (1 - sp.cos(sp.sqrt(_u))) / _u,
    "S": sp.sin(sp.sqrt(_u)) / sp.sqrt(_u),
}


def _make_numeric(expr):
    closed = sp.lambdify(_u, expr, "math")
    ser = sp.series(expr, _u, 0, N_SERIES).removeO()
    coeffs = [float(c) for c in sp.Poly(ser, _u).all_coeffs()]  # highest power first (Horner order)

    def f(x: float) -> float:
        x = float(x)
        if x < U_SERIES:
            acc = 0.0
            for c in coeffs:
                acc = acc * x + c
            return acc
        return closed(x)

    return f


NUMERIC = {}
_FUNCS = {}


def _build_functions():
    for base, expr in _CLOSED.items():
        names = [f"{base}{k}" for k in range(N_DERIV + 1)]
        classes = {}
        for k, name in enumerate(names):
            NUMERIC[name] = _make_numeric(sp.diff(expr, _u, k))

        for k, name in enumerate(names):
            def fdiff(self, argindex=1, _k=k, _names=names, _classes=classes):
                if _k + 1 >= len(_names):
                    raise NotImplementedError("derivative order exhausted")
                return _classes[_names[_k + 1]](self.args[0])

            classes[name] = type(name, (sp.Function,), {"nargs": 1, "fdiff": fdiff})
        _FUNCS[base] = classes[names[0]]


_build_functions()


# --------------------------------------------------------------------------------------------------------------
# Symbolic derivation (cached)
# --------------------------------------------------------------------------------------------------------------
def symbolic_position(tx, ty, s, xi):
    """Position of the point at arc length xi*s for bend vector theta: xi * p(xi*theta) in closed form."""
    C, S = _FUNCS["C"], _FUNCS["S"]
    a, b = xi * tx, xi * ty
    u = a**2 + b**2
    return sp.Matrix([xi * s * a * C(u), xi * s * b * C(u), xi * s * S(u)])


@functools.lru_cache(maxsize=1)
def derive():
    """Euler-Lagrange equations of a unit point mass at xi*p(xi*theta); returns lambdified callables."""
    tx, ty, dtx, dty = sp.symbols("theta_x theta_y dtheta_x dtheta_y", real=True)
    s, xi = sp.symbols("s xi", positive=True)
    gx, gy, gz = sp.symbols("g_x g_y g_z", real=True)
    q = sp.Matrix([tx, ty])
    qd = sp.Matrix([dtx, dty])
    x = symbolic_position(tx, ty, s, xi)
    J = x.jacobian(q)
    v = J * qd
    T = (v.T * v)[0, 0] / 2
    V = -(gx * x[0] + gy * x[1] + gz * x[2])
    L = T - V
    dL_dqd = sp.Matrix([sp.diff(L, w) for w in qd])
    dL_dq = sp.Matrix([sp.diff(L, w) for w in q])
    M = dL_dqd.jacobian(qd)                          # = J^T J (checked in the tests)
    b = dL_dqd.jacobian(q) * qd - dL_dq              # velocity-quadratic terms and gravity
    args = (tx, ty, dtx, dty, s, xi, gx, gy, gz)
    mods = [NUMERIC, "math"]
    f_dyn = sp.lambdify(args, [M[0, 0], M[0, 1], M[1, 1], b[0], b[1]], modules=mods, cse=True)
    f_kin = sp.lambdify((tx, ty, s, xi), [x[0], x[1], x[2], J[0, 0], J[0, 1], J[1, 0], J[1, 1], J[2, 0], J[2, 1]],
                        modules=mods, cse=True)
    # second derivative of the position along a path: a = J theta_dd + hvec (used for self-checks only)
    hvec = sp.Matrix([(sp.Matrix([x[k]]).jacobian(q) * qd)[0, 0] for k in range(3)]).jacobian(q) * qd
    f_bias = sp.lambdify((tx, ty, dtx, dty, s, xi), list(hvec), modules=mods, cse=True)
    # the kinetic-energy gradient dT/dtheta of the unit mass (the momentum observer's beta term)
    f_kinetic_gradient = sp.lambdify((tx, ty, dtx, dty, s, xi), [sp.diff(T, w) for w in q], modules=mods, cse=True)
    return {"f_dyn": f_dyn, "f_kin": f_kin, "f_bias": f_bias, "f_kinetic_gradient": f_kinetic_gradient,
            "symbols": args, "M": M, "J": J, "x": x, "b": b, "T": T, "V": V}


# --------------------------------------------------------------------------------------------------------------
# Parameters, inputs
# --------------------------------------------------------------------------------------------------------------
@dataclass
class Params:
    """Defaults are those of the FMU's public interface (fmus/tendril/model_config.h)."""
    s: float = 0.931
    m_tip: float = 0.012
    m_rod: float = 0.0
    R: float = 0.005
    EI: float = 0.158
    k_t: float = 5000.0
    c_t: float = 2.0
    T0: float = 5.0
    B: float = 6.1e-3
    tau_m: float = 0.01
    T_max: float = 222.0
    g_x: float = 0.0
    g_y: float = 0.0
    g_z: float = 9.81
    actuation: float = 0.0
    contact_exponent: float = 1.0
    theta_x_start: float = 0.0
    theta_y_start: float = 0.0
    dtheta_x_start: float = 0.0
    dtheta_y_start: float = 0.0
    substep: float = 1e-4

    @property
    def K_b(self) -> float:
        return self.EI / self.s

    def updated(self, d: dict) -> "Params":
        known = {k: float(v) for k, v in d.items() if k in self.__dataclass_fields__}
        return replace(self, **known)


@dataclass
class Obstacle:
    n: tuple = (0.0, 0.0, 0.0)
    d: float = 0.0
    v: tuple = (0.0, 0.0, 0.0)
    stiffness: float = 2000.0
    damping: float = 0.3
    slot: int = 0               # its FMU slot k (obstacle_<k>_...); 0 = its place in the list


@dataclass
class Sphere:
    c: tuple = (0.0, 0.0, 0.0)
    radius: float = 0.0
    v: tuple = (0.0, 0.0, 0.0)
    stiffness: float = 2000.0
    damping: float = 0.3
    slot: int = 0               # its FMU slot k (sphere_<k>_...); 0 = its place in the list


@dataclass
class Inputs:
    u_cmd: list = field(default_factory=lambda: [0.0, 0.0, 0.0])
    T_cmd: list = field(default_factory=lambda: [5.0, 5.0, 5.0])
    pulse_onset: float = 0.0
    pulse_duration: float = 0.0
    pulse_peak: float = 0.0
    pulse_dir: tuple = (1.0, 0.0, 0.0)
    pulse_shape: float = 0.0
    obstacles: list = field(default_factory=list)   # list of Obstacle (up to 6)
    spheres: list = field(default_factory=list)     # list of Sphere (up to 2)

    @classmethod
    def from_fmu_dict(cls, d: dict, base: "Inputs | None" = None) -> "Inputs":
        """Build from FMU-style input names (u_cmd_1, pulse_1_peak, obstacle_2_nx, sphere_1_cx, ...), on top of
        `base`."""
        inp = cls() if base is None else cls(
            u_cmd=list(base.u_cmd), T_cmd=list(base.T_cmd), pulse_onset=base.pulse_onset,
            pulse_duration=base.pulse_duration, pulse_peak=base.pulse_peak, pulse_dir=tuple(base.pulse_dir),
            pulse_shape=base.pulse_shape, obstacles=[replace(o) for o in base.obstacles],
            spheres=[replace(o) for o in base.spheres])
        obst = {o.slot or i: o for i, o in enumerate(inp.obstacles, start=1)}
        spheres = {o.slot or i: o for i, o in enumerate(inp.spheres, start=1)}
        pdir = list(inp.pulse_dir)
        for k, val in d.items():
            val = float(val)
            if k.startswith("u_cmd_"):
                inp.u_cmd[int(k[-1]) - 1] = val
            elif k.startswith("T_cmd_"):
                inp.T_cmd[int(k[-1]) - 1] = val
            elif k.startswith("pulse_1_dir_"):
                pdir["xyz".index(k[-1])] = val
            elif k.startswith("pulse_1_"):
                setattr(inp, "pulse_" + k[len("pulse_1_"):], val)
            elif k.startswith("sphere_"):
                _, idx, fld = k.split("_", 2)
                o = spheres.setdefault(int(idx), Sphere(slot=int(idx)))
                if fld in ("cx", "cy", "cz", "vx", "vy", "vz"):
                    name = fld[0]
                    vec = list(getattr(o, name)); vec["xyz".index(fld[1])] = val; setattr(o, name, tuple(vec))
                else:
                    setattr(o, fld, val)
            elif k.startswith("obstacle_"):
                _, idx, fld = k.split("_", 2)
                o = obst.setdefault(int(idx), Obstacle(slot=int(idx)))
                if fld in ("nx", "ny", "nz"):
                    n = list(o.n); n["xyz".index(fld[1])] = val; o.n = tuple(n)
                elif fld in ("vx", "vy", "vz"):
                    v = list(o.v); v["xyz".index(fld[1])] = val; o.v = tuple(v)
                else:
                    setattr(o, fld, val)
            else:
                raise KeyError(k)
        inp.pulse_dir = tuple(pdir)
        inp.obstacles = [obst[i] for i in sorted(obst)]
        inp.spheres = [spheres[i] for i in sorted(spheres)]
        return inp


# --------------------------------------------------------------------------------------------------------------
# The oracle model
# --------------------------------------------------------------------------------------------------------------
def gauss_points_01(n=4):
    x, w = np.polynomial.legendre.leggauss(n)
    return (x + 1.0) / 2.0, w / 2.0


class TendrilOracle:
    # state layout: theta_x, theta_y, dtheta_x, dtheta_y, u1, u2, u3, Ix, Iy, Iz
    def __init__(self, params: Params | None = None):
        self.p = params or Params()
        d = derive()
        self._dyn = d["f_dyn"]
        self._kin = d["f_kin"]
        xi, w = gauss_points_01(4)
        self.points = [(1.0, self.p.m_tip)]
        if self.p.m_rod != 0.0:
            self.points += [(float(a), float(self.p.m_rod * b)) for a, b in zip(xi, w)]

    # ---- kinematics -----------------------------------------------------------------------------------------
    def tip(self, theta):
        r = self._kin(theta[0], theta[1], self.p.s, 1.0)
        pos = np.array(r[0:3])
        J = np.array([[r[3], r[4]], [r[5], r[6]], [r[7], r[8]]])
        return pos, J

    def mass_matrix(self, theta):
        P = self.p
        M = np.zeros((2, 2))
        for xi, m in self.points:
            m00, m01, m11, _, _ = self._dyn(theta[0], theta[1], 0.0, 0.0, P.s, xi, 0.0, 0.0, 0.0)
            M += m * np.array([[m00, m01], [m01, m11]])
        return M

    # ---- forces -----------------------------------------------------------------------------------------------
    def tensions(self, theta, dtheta, umot, inp: Inputs):
        P = self.p
        if P.actuation >= 0.5:
            return [min(max(T, 0.0), P.T_max) for T in inp.T_cmd]
        out = []
        for i, (ux, uy) in enumerate(U_DIRS):
            e = -P.R * (ux * theta[0] + uy * theta[1]) + umot[i] + P.T0 / P.k_t
            de = -P.R * (ux * dtheta[0] + uy * dtheta[1]) + (inp.u_cmd[i] - umot[i]) / P.tau_m
            out.append(max(0.0, P.k_t * e + P.c_t * de) if e > 0.0 else 0.0)
        return out

    def _hunt_crossley(self, delta, ddot, stiffness, damping):
        return max(0.0, stiffness * delta ** self.p.contact_exponent * (1.0 + 1.5 * damping * ddot))

    def contact_forces(self, pos, vel, t, t_step, inp: Inputs):
        """(total obstacle force, flag, normal forces of inp.obstacles, of inp.spheres (in list order));
        frictionless."""
        F = np.zeros(3)
        planes, spheres = [], []
        for o in inp.obstacles:
            n = np.asarray(o.n, float)
            Fn = 0.0
            if np.any(n):
                n = n / np.linalg.norm(n)
                vo = np.asarray(o.v, float)
                delta = o.d + float(n @ vo) * (t - t_step) - float(n @ pos)
                if delta > 0.0:
                    Fn = self._hunt_crossley(delta, float(n @ (vo - vel)), o.stiffness, o.damping)
            planes.append(Fn)
            F += Fn * n
        for o in inp.spheres:
            Fn = 0.0
            if o.radius > 0.0:
                vo = np.asarray(o.v, float)
                r = np.asarray(pos, float) - (np.asarray(o.c, float) + vo * (t - t_step))
                dist = float(np.linalg.norm(r))
                delta = o.radius - dist
                if delta > 0.0:
                    n = r / dist
                    Fn = self._hunt_crossley(delta, -float(n @ (np.asarray(vel) - vo)), o.stiffness, o.damping)
                    F += Fn * n
            spheres.append(Fn)
        flag = 1.0 if any(f > 0.0 for f in planes + spheres) else 0.0
        return F, flag, planes, spheres

    def contact_force(self, pos, vel, t, t_step, inp: Inputs):
        F, flag, _, _ = self.contact_forces(pos, vel, t, t_step, inp)
        return F, flag

    @staticmethod
    def pulse_force(t, inp: Inputs):
        if inp.pulse_duration <= 0.0 or not (inp.pulse_onset <= t < inp.pulse_onset + inp.pulse_duration):
            return np.zeros(3)
        dvec = np.asarray(inp.pulse_dir, float)
        dvec = dvec / np.linalg.norm(dvec)
        if inp.pulse_shape >= 0.5:
            mag = inp.pulse_peak
        else:
            mag = inp.pulse_peak * math.sin(math.pi * (t - inp.pulse_onset) / inp.pulse_duration)
        return mag * dvec

    # ---- right-hand side ----------------------------------------------------------------------------------------
    def rhs(self, t, x, inp: Inputs, t_step=0.0, details=False):
        P = self.p
        th = (x[0], x[1])
        dth = (x[2], x[3])
        umot = x[4:7]
        M00 = M01 = M11 = 0.0
        b0 = b1 = 0.0
        for xi, m in self.points:
            m00, m01, m11, c0, c1 = self._dyn(th[0], th[1], dth[0], dth[1], P.s, xi, P.g_x, P.g_y, P.g_z)
            M00 += m * m00; M01 += m * m01; M11 += m * m11
            b0 += m * c0; b1 += m * c1
        pos, J = self.tip(th)
        vel = J @ np.array(dth)
        Tn = self.tensions(th, dth, umot, inp)
        Fc, flag, planes, spheres = self.contact_forces(pos, vel, t, t_step, inp)
        Fp = self.pulse_force(t, inp)
        F = Fc + Fp
        JtF = J.T @ F
        Q0 = P.R * sum(T * u[0] for T, u in zip(Tn, U_DIRS)) - P.K_b * th[0] - P.B * dth[0] + JtF[0] - b0
        Q1 = P.R * sum(T * u[1] for T, u in zip(Tn, U_DIRS)) - P.K_b * th[1] - P.B * dth[1] + JtF[1] - b1
        det = M00 * M11 - M01 * M01
        a0 = (M11 * Q0 - M01 * Q1) / det
        a1 = (M00 * Q1 - M01 * Q0) / det
        du = [(inp.u_cmd[i] - umot[i]) / P.tau_m for i in range(3)]
        dx = np.array([dth[0], dth[1], a0, a1, du[0], du[1], du[2], F[0], F[1], F[2]])
        if details:
            return dx, dict(pos=pos, vel=vel, T=Tn, Fc=Fc, Fp=Fp, flag=flag, J=J, planes=planes, spheres=spheres)
        return dx

    # ---- integration ----------------------------------------------------------------------------------------------
    def initial_state(self):
        P = self.p
        return np.array([P.theta_x_start, P.theta_y_start, P.dtheta_x_start, P.dtheta_y_start,
                         0.0, 0.0, 0.0, 0.0, 0.0, 0.0])

    def n_substeps(self, h):
        return max(1, math.ceil(h / self.p.substep - 1e-9))

    def step(self, x, t, h, inp: Inputs, split_at_pulse=True):
        """One communication step by RK4; the impulse states restart at 0.

        The step is cut at the pulse's onset and end (where the forcing has kinks or jumps, which a plain RK4
        substep would sample at its stage times only, with O(h) errors), and each piece into equal substeps of at
        most `substep`. Contact kinks are state-dependent and left to RK4 (their error is ~1e-8 here)."""
        x = np.array(x, float)
        x[7:10] = 0.0
        cuts = [t, t + h]
        if split_at_pulse and inp.pulse_duration > 0.0:
            for b in (inp.pulse_onset, inp.pulse_onset + inp.pulse_duration):
                if t + 1e-15 < b < t + h - 1e-15:
                    cuts.append(b)
        cuts.sort()
        for a, b in zip(cuts[:-1], cuts[1:]):
            n = self.n_substeps(b - a)
            hs = (b - a) / n
            for k in range(n):
                tk = a + k * hs
                k1 = self.rhs(tk, x, inp, t)
                k2 = self.rhs(tk + hs / 2, x + hs / 2 * k1, inp, t)
                k3 = self.rhs(tk + hs / 2, x + hs / 2 * k2, inp, t)
                k4 = self.rhs(tk + hs, x + hs * k3, inp, t)
                x = x + hs / 6.0 * (k1 + 2 * k2 + 2 * k3 + k4)
        return x

    def outputs(self, t, x, inp: Inputs, t_step):
        P = self.p
        _, det = self.rhs(t, x, inp, t_step, details=True)
        th = x[0:2]
        out = {
            "theta_x": x[0], "theta_y": x[1], "dtheta_x": x[2], "dtheta_y": x[3],
            "tip_x": det["pos"][0], "tip_y": det["pos"][1], "tip_z": det["pos"][2],
            "tip_vx": det["vel"][0], "tip_vy": det["vel"][1], "tip_vz": det["vel"][2],
            "F_contact_x": det["Fc"][0], "F_contact_y": det["Fc"][1], "F_contact_z": det["Fc"][2],
            "F_external_x": det["Fp"][0], "F_external_y": det["Fp"][1], "F_external_z": det["Fp"][2],
        }
        # the one contact site, the tip (docs/fmu-interface.md): obstacle or pulse force acting
        contact = 1.0 if det["flag"] or np.any(det["Fp"] != 0.0) else 0.0
        normal = np.cross(det["J"][:, 0], det["J"][:, 1])
        normal = normal / np.linalg.norm(normal)
        out["site_1_contact"] = contact
        for j, a in enumerate("xyz"):
            out[f"site_1_ref_{a}"] = det["pos"][j]
            out[f"site_1_force_{a}"] = det["Fc"][j] + det["Fp"][j]
            out[f"site_1_point_{a}"] = det["pos"][j] if contact else 0.0
            out[f"site_1_impulse_{a}"] = x[7 + j]
            out[f"site_1_unobservable_{a}"] = normal[j]
        for i, (ux, uy) in enumerate(U_DIRS, start=1):
            out[f"L_{i}"] = P.s - P.R * (ux * th[0] + uy * th[1])
            out[f"T_{i}"] = det["T"][i - 1]
            out[f"u_{i}"] = x[3 + i]
        return out

    def simulate(self, t_end, h=1e-3, inputs: Inputs | None = None, schedule=None, names=None):
        """Fixed-step run; schedule: {step index: FMU-style input dict applied before that step}.
        Returns (times, dict name -> array) sampled after every step (times = (k+1) h)."""
        inp = inputs or Inputs()
        x = self.initial_state()
        nsteps = int(round(t_end / h))
        names = names or ["theta_x", "theta_y"]
        res = {k: np.empty(nsteps) for k in names}
        times = np.empty(nsteps)
        for k in range(nsteps):
            if schedule and k in schedule:
                inp = Inputs.from_fmu_dict(schedule[k], inp)
            t = k * h
            x = self.step(x, t, h, inp)
            times[k] = (k + 1) * h
            if names == ["theta_x", "theta_y"]:
                res["theta_x"][k] = x[0]; res["theta_y"][k] = x[1]
            else:
                out = self.outputs((k + 1) * h, x, inp, t)
                for nm in names:
                    res[nm][k] = out[nm]
        return times, res

    def simulate_ivp(self, t_end, inputs: Inputs | None = None, t_eval=None, rtol=1e-12, atol=1e-13):
        """Reference by scipy's DOP853 (smooth forcing only: no pulses, no contact)."""
        from scipy.integrate import solve_ivp
        inp = inputs or Inputs()
        sol = solve_ivp(lambda t, x: self.rhs(t, x, inp, 0.0), (0.0, t_end), self.initial_state(),
                        method="DOP853", rtol=rtol, atol=atol, t_eval=t_eval)
        assert sol.success, sol.message
        return sol

    # ---- statics / energy ------------------------------------------------------------------------------------------
    def static_residual(self, theta, inp: Inputs, umot):
        """Generalized-force balance at rest: R sum T_i u_i - K_b theta - sum_j m_j b_j(theta, 0)."""
        P = self.p
        th = (float(theta[0]), float(theta[1]))
        b = np.zeros(2)
        for xi, m in self.points:
            r = self._dyn(th[0], th[1], 0.0, 0.0, P.s, xi, P.g_x, P.g_y, P.g_z)
            b += m * np.array(r[3:5])
        Tn = self.tensions(th, (0.0, 0.0), umot, Inputs(u_cmd=list(umot), T_cmd=list(inp.T_cmd)))
        Q = P.R * sum(T * np.array(u) for T, u in zip(Tn, U_DIRS)) - P.K_b * np.array(th)
        return Q - b

    def static_solve(self, inp: Inputs, guess=(0.0, 0.0)):
        from scipy.optimize import root
        umot = list(inp.u_cmd) if self.p.actuation < 0.5 else [0.0, 0.0, 0.0]
        sol = root(lambda th: self.static_residual(th, inp, umot), np.asarray(guess, float), method="hybr",
                   options={"xtol": 1e-12})
        assert sol.success, sol.message
        assert np.max(np.abs(self.static_residual(sol.x, inp, umot))) < 1e-12
        return sol.x

    def energy(self, x):
        """Kinetic + bending + tendon-spring (position mode, taut) + gravity, for the tip mass only."""
        P = self.p
        pos, J = self.tip(x[0:2])
        v = J @ x[2:4]
        E = 0.5 * P.m_tip * v @ v + 0.5 * P.K_b * (x[0] ** 2 + x[1] ** 2)
        E -= P.m_tip * (P.g_x * pos[0] + P.g_y * pos[1] + P.g_z * pos[2])
        for i, (ux, uy) in enumerate(U_DIRS):
            e = -P.R * (ux * x[0] + uy * x[1]) + x[4 + i] + P.T0 / P.k_t
            E += 0.5 * P.k_t * max(e, 0.0) ** 2
        return E
