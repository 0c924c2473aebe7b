"""Time-optimal reference profiles under the same speed limits, in CasADi (the only module that imports
casadi, on first use, so that importing planner does not load it): a velocity-squared LP (HiGHS, or
CLP) without a jerk limit -- a lower bound -- and the jerk-limited optimum, a nonconvex NLP solved by
IPOPT from the LP's solution.

With ``b_i = v(s_i)**2`` at nodes ``s_0 = 0 < ... < s_N = L`` (the zone borders, subdivided to at
most ``ds_max_m``) and constant acceleration between nodes (``b_{i+1} - b_i = 2 a_i (s_{i+1} - s_i)``):

    maximise    sum_i b_i
    subject to  0 <= b_i <= min(w over the zones touching s_i)**2
                |b_{i+1} - b_i| <= 2 a_max (s_{i+1} - s_i)
                b_0 = b_N = 0

The feasible set is closed under pointwise maximum, so the maximiser is the pointwise largest
profile, which is also the one of least traversal time ``sum 2 ds / (v_i + v_{i+1})`` (the
classic forward-backward result). Jerk is not limited here: the optimum is a lower bound for any
jerk-limited profile.

The jerk-limited optimum (:func:`jerk_limited_optimum`) adds, with speeds ``v_i`` and accelerations
``a_i`` at the nodes (trapezoidal in s, ``dt_i = 2 ds_i / (v_i + v_{i+1})``):

    v_{i+1}**2 - v_i**2 = (a_i + a_{i+1}) ds_i          (dynamics)
    |a_{i+1} - a_i| <= j_max dt_i                       (|jerk| <= j_max, bilinear: nonconvex)
    a_0 = a_N = 0

and minimises ``sum dt_i``, where an interval that starts or ends at rest lasts ``3 ds / v`` (exact
for the jerk ramp from rest, ``s = j t^3 / 6``). Nodes are refined
geometrically (from 1e-4 m) next to the rest points, where the profile is steepest.
"""

from __future__ import annotations

import contextlib
import math
import signal
import threading
from collections.abc import Iterator
from dataclasses import dataclass

import numpy as np

from perception import InputError

from ._ruckig import ProfileCase


@contextlib.contextmanager
def _keep_interrupts() -> Iterator[None]:
    """Re-raise a Ctrl-C that a CasADi solver swallowed.

    CasADi's solvers poll Python's signals while they iterate and turn a pending Ctrl-C into a
    warning and an early stop (IPOPT's ``KeyboardInterruptException``), so the caller would carry
    on as if nothing happened: a study or a regression run could not be interrupted. The SIGINT
    handler is wrapped for the call (main thread only) and the interrupt raised again after it.
    """
    previous = signal.getsignal(signal.SIGINT)
    if threading.current_thread() is not threading.main_thread() or not callable(previous):
        yield
        return
    seen: list[int] = []

    def on_sigint(signum: int, frame: object) -> None:
        seen.append(signum)
        previous(signum, frame)

    signal.signal(signal.SIGINT, on_sigint)
    try:
        yield
    finally:
        signal.signal(signal.SIGINT, previous)
        if seen:
            raise KeyboardInterrupt


__all__ = ["OptimalProfile", "jerk_limited_optimum", "time_optimal_profile"]


@dataclass(frozen=True, repr=False, kw_only=True)
class OptimalProfile:
    """The LP optimum.

    Attributes
    ----------
    case : ProfileCase
    s_m, v_mps : (N + 1,) float64 ndarray
        Nodes and the optimal speed there.
    a_mps2 : (N,) float64 ndarray
        Constant acceleration between nodes.
    t_s : (N + 1,) float64 ndarray
        Time at each node.
    time_s : float
        The minimum traversal time, s.
    solver : str
        The solver used ("highs"/"clp" for the LP, "ipopt" for the jerk-limited NLP).
    converged : bool
        The solver reported success.
    """

    case: ProfileCase
    s_m: np.ndarray
    v_mps: np.ndarray
    a_mps2: np.ndarray
    t_s: np.ndarray
    time_s: float
    solver: str
    converged: bool = True

    def __repr__(self) -> str:
        return (
            f"OptimalProfile(time_s={self.time_s!r}, nodes={len(self.s_m)}, solver={self.solver!r}, "
            f"converged={self.converged!r}, case={self.case!r})"
        )


def _nodes(case: ProfileCase, ds_max: float, refine_ends: bool = False) -> tuple[np.ndarray, np.ndarray]:
    """Nodes (N + 1,) and their speed-squared bounds."""
    b, w = case.boundaries_m, case.limit_mps
    n_sub = np.maximum(1, np.ceil(np.diff(b) / ds_max).astype(np.int64))
    zone = np.repeat(np.arange(len(w)), n_sub)
    frac = (np.arange(n_sub.sum()) - np.repeat(np.cumsum(n_sub) - n_sub, n_sub)) / np.repeat(n_sub, n_sub)
    s = np.append(b[zone] + frac * (b[zone + 1] - b[zone]), b[-1])
    if refine_ends:
        length = float(b[-1])
        ramp = 1e-4 * 1.3 ** np.arange(40)
        ramp = ramp[ramp < min(ds_max, 0.25 * length)]
        s = np.unique(np.concatenate([s, ramp, length - ramp]))
    k = np.clip(np.searchsorted(b, s, side="right") - 1, 0, len(w) - 1)
    left = w[k]  # zone starting at (or containing) the node
    k_end = np.clip(np.searchsorted(b, s, side="left") - 1, 0, len(w) - 1)
    right = w[k_end]  # zone ending at the node
    ub = np.minimum(left, right) ** 2
    ub[0] = ub[-1] = 0.0
    return s, ub


def time_optimal_profile(
    case: ProfileCase, *, ds_max_m: float = 0.05, solver: str = "highs"
) -> OptimalProfile:
    """Minimum-time speed profile from rest to rest under the zone limits and ``a_max`` (no jerk).

    Parameters
    ----------
    case : ProfileCase
        Its ``boundaries_m``, ``limit_mps`` and ``a_max_mps2`` (``j_max_mps3`` and ``dt_s`` unused).
    ds_max_m : float
        Longest interval between nodes, m.
    solver : {"highs", "clp"}
        CasADi conic plugin.

    Returns
    -------
    OptimalProfile
    """
    import casadi

    if not (math.isfinite(ds_max_m) and ds_max_m > 0):
        raise InputError(f"ds_max_m must be > 0, got {ds_max_m!r}")
    if solver not in ("highs", "clp") or not casadi.has_conic(solver):
        raise InputError(
            f"conic solver '{solver}' is not available in this CasADi build (use 'highs' or 'clp')"
        )
    s, ub = _nodes(case, ds_max_m)
    n = len(s)
    ds = np.diff(s)
    # rows: b_{i+1} - b_i in [-2 a ds, 2 a ds]
    rows = np.repeat(np.arange(n - 1), 2)
    cols = np.stack([np.arange(n - 1), np.arange(1, n)], axis=1).ravel()
    vals = np.tile([-1.0, 1.0], n - 1)
    sp = casadi.Sparsity.triplet(n - 1, n, rows.tolist(), cols.tolist())
    a_mat = casadi.DM(sp, vals)
    opts = {"highs": {"output_flag": False}} if solver == "highs" else {"clp": {"verbose": 0}}
    lp = casadi.conic("speed_lp", solver, {"a": sp, "h": casadi.Sparsity(n, n)}, opts)
    bound = 2.0 * case.a_max_mps2 * ds
    with _keep_interrupts():
        sol = lp(g=-np.ones(n), a=a_mat, lba=-bound, uba=bound, lbx=np.zeros(n), ubx=ub)
    b = np.clip(np.asarray(sol["x"]).ravel(), 0.0, ub)
    v = np.sqrt(b)
    dt = 2.0 * ds / np.maximum(v[:-1] + v[1:], 1e-300)
    t = np.concatenate([[0.0], np.cumsum(dt)])
    return OptimalProfile(
        case=case,
        s_m=s,
        v_mps=v,
        a_mps2=np.diff(b) / (2.0 * ds),
        t_s=t,
        time_s=float(t[-1]),
        solver=solver,
    )


def jerk_limited_optimum(
    case: ProfileCase, *, ds_max_m: float = 0.1, warm: OptimalProfile | None = None, max_iter: int = 300
) -> OptimalProfile:
    """Minimum-time profile under the zone limits, ``a_max`` and ``j_max`` (IPOPT; a local optimum
    of a nonconvex problem, started from the LP's solution).

    Parameters
    ----------
    case : ProfileCase
    ds_max_m : float
        Longest interval between nodes, m (refined near the rest points).
    warm : OptimalProfile, optional
        A start (the LP optimum of the case); computed when not given.
    max_iter : int
        IPOPT's iteration limit.

    Returns
    -------
    OptimalProfile
        ``solver = "ipopt"``; ``converged`` is IPOPT's success flag.
    """
    import casadi

    if not (math.isfinite(ds_max_m) and ds_max_m > 0):
        raise InputError(f"ds_max_m must be > 0, got {ds_max_m!r}")
    s, ub = _nodes(case, ds_max_m, refine_ends=True)
    n = len(s)
    ds = np.diff(s)
    warm = warm or time_optimal_profile(case)
    v0 = np.minimum(np.interp(s, warm.s_m, warm.v_mps), np.sqrt(ub))
    a0 = np.clip(np.gradient(v0**2, s) / 2.0, -case.a_max_mps2, case.a_max_mps2)
    a0[0] = a0[-1] = 0.0
    v = casadi.SX.sym("v", n)
    a = casadi.SX.sym("a", n)
    vs = v[:-1] + v[1:]
    dsx = casadi.DM(ds)
    # time: trapezoid in s, except the intervals at rest (jerk ramp: t = 3 s / v)
    factor = np.full(n - 1, 2.0)
    factor[0] = factor[-1] = 3.0
    f = casadi.sum1(casadi.DM(factor) * dsx / (vs + 1e-9))
    dyn = v[1:] ** 2 - v[:-1] ** 2 - (a[:-1] + a[1:]) * dsx
    jerk = (a[1:] - a[:-1]) * vs
    g = casadi.vertcat(dyn, jerk)
    jb = factor * case.j_max_mps3 * ds  # |da| <= j dt with the same dt as the objective
    lbg = np.concatenate([np.zeros(n - 1), -jb])
    ubg = np.concatenate([np.zeros(n - 1), jb])
    lbx = np.concatenate([np.zeros(n), np.full(n, -case.a_max_mps2)])
    ubx = np.concatenate([np.sqrt(ub), np.full(n, case.a_max_mps2)])
    lbx[n] = ubx[n] = lbx[-1] = ubx[-1] = 0.0  # at rest: a = 0 at both ends
    opts = {"ipopt.print_level": 0, "ipopt.sb": "yes", "print_time": False, "ipopt.max_iter": max_iter}
    solver = casadi.nlpsol("jerk_nlp", "ipopt", {"x": casadi.vertcat(v, a), "f": f, "g": g}, opts)
    with _keep_interrupts():
        sol = solver(x0=np.concatenate([v0, a0]), lbx=lbx, ubx=ubx, lbg=lbg, ubg=ubg)
    x = np.asarray(sol["x"]).ravel()
    vv, aa = np.clip(x[:n], 0.0, None), x[n:]
    dt = factor * ds / np.maximum(vv[:-1] + vv[1:], 1e-300)
    t = np.concatenate([[0.0], np.cumsum(dt)])
    return OptimalProfile(
        case=case,
        s_m=s,
        v_mps=vv,
        a_mps2=0.5 * (aa[:-1] + aa[1:]),
        t_s=t,
        time_s=float(t[-1]),
        solver="ipopt",
        converged=bool(solver.stats()["success"]),
    )
