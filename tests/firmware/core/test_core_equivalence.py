"""The core's observer + feedback (float and fixed builds, via ctypes) against a float64 numpy
reference on a random stable 12-state system and a recorded measurement sequence."""

import ctypes as C

import numpy as np
import pytest
from scipy.linalg import solve_discrete_are

from core_ctypes import NO, NS, GainsEntry, GainsParams, ObsState, load

N_STATES = 12
N_TICKS = 3000


def _design(seed, n_ticks=N_TICKS):
    """Random stable discrete plant (Phi, Gamma, C) with DLQR K and predictor DLQE L."""
    rng = np.random.default_rng(seed)
    n = N_STATES
    A = rng.normal(size=(n, n))
    A *= 0.97 / max(abs(np.linalg.eigvals(A)))
    B = rng.normal(size=(n, 1)) * 0.1
    Cm = rng.normal(size=(NO, n))
    P = solve_discrete_are(A, B, np.eye(n), np.eye(1))
    K = np.linalg.solve(B.T @ P @ B + np.eye(1), B.T @ P @ A)  # u = -K x
    Q = solve_discrete_are(A.T, Cm.T, np.eye(n), np.eye(NO) * 0.1)
    L = A @ Q @ Cm.T @ np.linalg.inv(Cm @ Q @ Cm.T + np.eye(NO) * 0.1)  # predictor gain
    # a recorded measurement sequence: the true plant under the same feedback, with noise
    x = rng.normal(size=n)
    Y = np.empty((n_ticks, NO))
    xt = x.copy()
    xh = np.zeros(n)
    for k in range(n_ticks):
        Y[k] = Cm @ xt + rng.normal(scale=1e-3, size=NO)
        u = float(-(K @ xh)[0])
        xh = A @ xh + B[:, 0] * u + L @ (Y[k] - Cm @ xh)
        xt = A @ xt + B[:, 0] * u
    return A, B[:, 0], Cm, K[0], L, Y


def _qbits(M, headroom=1.0):
    """Fractional bits so that |M| * headroom fits int32 with one spare bit."""
    m = float(np.max(np.abs(M))) * headroom
    return int(30 - max(0, int(np.ceil(np.log2(m))) if m > 0 else 0))


def _entry(A, B, Cm, K, L, qx, qy, qu):
    e = GainsEntry()
    e.n_states = N_STATES
    e.airspeed_lo_m_s, e.airspeed_hi_m_s, e.design_airspeed_m_s, e.tick_hz = 0.0, 40.0, 20.0, 1000.0
    n = N_STATES
    for i in range(n):
        for j in range(n):
            e.PhiT[j * NS + i] = A[i, j]
        e.Gamma[i] = B[i]
        e.K[i] = K[i]
        for m in range(NO):
            e.LT[m * NS + i] = L[i, m]
            e.C[m * NS + i] = Cm[m, i]
    q = e.q
    q.phi, q.gamma, q.l, q.c, q.k = _qbits(A), _qbits(B), _qbits(L), _qbits(Cm), _qbits(K)
    q.x, q.y, q.u = qx, qy, qu
    return e


def _f32(e, name, shape):
    return np.array(getattr(e, name), dtype=np.float64).reshape(shape)


def _run_core(lib, e, Y):
    s = ObsState()
    lib.obs_init(C.byref(s))
    X = np.empty((len(Y), N_STATES))
    U = np.empty(len(Y))
    y = (C.c_float * NO)()
    x = (C.c_float * NS)()
    for k, yk in enumerate(Y):
        u = lib.ctl_feedback_rad(C.byref(e), C.byref(s))
        y[0], y[1] = float(yk[0]), float(yk[1])
        assert lib.obs_step(C.byref(s), C.byref(e), y, C.c_float(u)) == 0
        U[k] = u
        lib.obs_xhat(C.byref(s), C.byref(e), x)
        X[k] = np.array(x[:N_STATES])
    return X, U


def _run_ref(A, B, Cm, K, L, Y):
    xh = np.zeros(N_STATES)
    X = np.empty((len(Y), N_STATES))
    U = np.empty(len(Y))
    for k, yk in enumerate(Y):
        u = float(-(K @ xh))
        xh = A @ xh + B * u + L @ (yk - Cm @ xh)
        U[k] = u
        X[k] = xh
    return X, U


@pytest.fixture(scope="module")
def case():
    A, B, Cm, K, L, Y = _design(7)
    Acl = A - np.outer(B, K) - L @ Cm
    assert max(abs(np.linalg.eigvals(Acl))) < 1
    amp = float(np.max(np.abs(_run_ref(A, B, Cm, K, L, Y)[0])))
    qx = 30 - int(np.ceil(np.log2(amp * 2)))
    qy = 30 - int(np.ceil(np.log2(np.max(np.abs(Y)) * 2)))
    qu = 24
    return A, B, Cm, K, L, Y, qx, qy, qu


def test_gain_entry_layout_matches_c(case):
    A, B, Cm, K, L, Y, qx, qy, qu = case
    lib = load("float")
    e = _entry(A, B, Cm, K, L, qx, qy, qu)
    assert lib.gains_entry_finalize(C.byref(e)) == 0
    p = GainsParams(1000.0)
    assert lib.gains_entry_validate(C.byref(e), C.byref(p)) == 0
    e.PhiT[3 * NS + 5] += 1.0  # any content change is caught by the digest/quantisation checks
    assert lib.gains_entry_validate(C.byref(e), C.byref(p)) != 0


def test_float_build_matches_float64_reference(case):
    A, B, Cm, K, L, Y, qx, qy, qu = case
    lib = load("float")
    assert lib.obs_numeric_build() == b"float"
    e = _entry(A, B, Cm, K, L, qx, qy, qu)
    lib.gains_entry_finalize(C.byref(e))
    # reference on the float32-rounded matrices: the build under test sees exactly these
    Af, Bf, Cf = _f32(e, "PhiT", (NS, NS)).T[:12, :12], _f32(e, "Gamma", NS)[:12], _f32(e, "C", (NO, NS))[:, :12]
    Kf, Lf = _f32(e, "K", NS)[:12], _f32(e, "LT", (NO, NS)).T[:12]
    Xr, Ur = _run_ref(Af, Bf, Cf, Kf, Lf, Y.astype(np.float32).astype(np.float64))
    Xc, Uc = _run_core(lib, e, Y)
    scale = np.max(np.abs(Xr))
    assert np.max(np.abs(Xc - Xr)) / scale < 1e-5
    assert np.max(np.abs(Uc - Ur)) / np.max(np.abs(Ur)) < 1e-5


def _loop_gain_sum(Acl, n):
    """sum_k ||Acl^k||_inf for k < n: bounds how per-step errors accumulate in the loop. Past
    the point where a term is below 1e-15 of the sum the rest is left out, with the tail bounded
    by that factor (the terms decay geometrically: Acl is Schur stable)."""
    M = np.eye(len(Acl))
    total = 0.0
    for _ in range(n):
        term = np.linalg.norm(M, np.inf)
        total += term
        if term < 1e-15 * total:
            return total * (1.0 + 1e-9)
        M = M @ Acl
    return total


def _fixed_bound(e, A, B, Cm, K, L, Y, Xr, Ur, n_ticks):
    """The fixed build's documented error bound (obs_fixed.c, ctl_fixed.c) against the float64
    reference: (bound on |x^|, bound on |u|)."""
    q = e.q
    qx, qy, qu = q.x, q.y, q.u
    # Error bound. e_k = x^fixed - x^ref obeys e_{k+1} = Acl e_k + d_k, Acl = Phi - Gamma K - L C,
    # so |e|_inf <= S * max|d|, S = sum_k ||Acl^k||_inf. Per step |d| (inf-norm) is at most:
    #  the one rounding of each row's sum to Q(x): 2^-(qx+1)
    #  the innovation rounded to Q(y) and y quantised to Q(y): ||L||_inf * 2 * 2^-(qy+1), and the
    #  innovation re-expressed in Q(q.phi + qx - q.l) when that is coarser: ||L||_inf * 2^-(qe+1)
    #  u rounded to Q(u) inside ctl: ||Gamma||_inf * 2^-(qu+1), and u brought to
    #  Q(q.phi + qx - q.gamma) in the observer when that is coarser: ||Gamma||_inf * 2^-(qg+1)
    #  matrix quantisation, each entry within half an LSB of its format, acting on the
    #  largest |x^| and |y| seen: n 2^-(q.phi+1) |x| + (n ||Gamma|| 2^-(q.k+1) + 2^-(q.gamma+1) |u|)
    #  + 2 2^-(q.l+1) |innovation| + ||L|| n 2^-(q.c+1) |x|.
    # The matrices reach the fixed build through float32, which rounds them by 2^-24 relative
    # before quantisation; that adds n * 2^-24 * (||Phi|| |x| + ...), included via `rel`.
    n = N_STATES
    Acl = A - np.outer(B, K) - L @ Cm
    S = _loop_gain_sum(Acl, 4 * n_ticks)
    xmax, umax = np.max(np.abs(Xr)), np.max(np.abs(Ur))
    innov = np.max(np.abs(Y - (Cm @ np.vstack([np.zeros(n), Xr[:-1]]).T).T))
    nL, nG, nC, nK, nA = (np.max(np.sum(np.abs(M), axis=1)) for M in (L, B[:, None], Cm, K[None, :], A))
    lsb = lambda b: 2.0 ** -(b + 1)  # noqa: E731
    rel = 2.0**-24
    qe, qg = q.phi + qx - q.l, q.phi + qx - q.gamma
    d = (
        lsb(qx)
        + nL * (2 * lsb(qy) + (lsb(qe) if qe < qy else 0.0))
        + nG * (lsb(qu) + (lsb(qg) if qg < qu else 0.0))
        + n * (lsb(q.phi) + rel * np.max(np.abs(A))) * xmax
        + nG * n * (lsb(q.k) + rel * np.max(np.abs(K))) * xmax
        + n * (lsb(q.gamma) + rel * np.max(np.abs(B))) * umax
        + NO * (lsb(q.l) + rel * np.max(np.abs(L))) * innov
        + nL * n * (lsb(q.c) + rel * np.max(np.abs(Cm))) * xmax
    )
    bound = S * d
    return bound, nK * bound + 2 * lsb(qu) + n * lsb(q.k) * xmax


def test_fixed_build_matches_reference_within_q_format_bound(case):
    A, B, Cm, K, L, Y, qx, qy, qu = case
    lib = load("fixed")
    assert lib.obs_numeric_build() == b"fixed"
    e = _entry(A, B, Cm, K, L, qx, qy, qu)
    lib.gains_entry_finalize(C.byref(e))
    Xr, Ur = _run_ref(A, B, Cm, K, L, Y)
    Xc, Uc = _run_core(lib, e, Y)
    bound, ubound = _fixed_bound(e, A, B, Cm, K, L, Y, Xr, Ur, N_TICKS)
    err = np.max(np.abs(Xc - Xr))
    assert err <= bound, (err, bound)
    # the bound is meaningful: well below the signal, and the build is not trivially exact
    assert bound < 1e-3 * np.max(np.abs(Xr))
    assert err > 0
    assert np.max(np.abs(Uc - Ur)) <= ubound


@pytest.mark.parametrize("coarse_phi", [False, True])
def test_fixed_build_stays_within_its_bound_over_a_long_run(coarse_phi):
    """100,000 steps (100 s at 1 kHz) of another design: the per-step bound holds over the whole
    run, with the matrix formats chosen as for the design, and with Phi in a coarser format so
    that u and the innovation are rounded into the accumulator's format (q.phi + q.x below
    q.gamma + q.u and q.l + q.y, as in the rig's designs)."""
    n_ticks = 100_000
    A, B, Cm, K, L, Y = _design(11, n_ticks)
    amp = float(np.max(np.abs(_run_ref(A, B, Cm, K, L, Y)[0])))
    qx = 30 - int(np.ceil(np.log2(amp * 2)))
    qy = 30 - int(np.ceil(np.log2(np.max(np.abs(Y)) * 2)))
    lib = load("fixed")
    e = _entry(A, B, Cm, K, L, qx, qy, 30)
    if coarse_phi:
        e.q.phi = min(e.q.gamma + e.q.u, e.q.l + qy) - qx - 3
    assert lib.gains_entry_finalize(C.byref(e)) == 0
    if coarse_phi:
        assert e.q.phi + qx - e.q.gamma < e.q.u and e.q.phi + qx - e.q.l < qy
    Xr, Ur = _run_ref(A, B, Cm, K, L, Y)
    Xc, Uc = _run_core(lib, e, Y)
    bound, ubound = _fixed_bound(e, A, B, Cm, K, L, Y, Xr, Ur, n_ticks)
    err = np.max(np.abs(Xc - Xr))
    assert 0 < err <= bound, (err, bound)
    assert bound < 1e-3 * np.max(np.abs(Xr))
    assert np.max(np.abs(Uc - Ur)) <= ubound
