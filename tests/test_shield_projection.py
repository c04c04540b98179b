"""Projection (eq. 14): constraints hold, inactive passthrough, fallback, input errors."""

import numpy as np
import pytest

from rsis_gym.robot import RobotModel
from rsis_gym.state import ControllerView, HumanBounds, HumanEstimate
from shields import SafeSetAlgorithm, ShieldInputError
from shields.projection import SafeProjection


def test_solution_satisfies_constraints_and_box():
    rng = np.random.default_rng(0)
    proj = SafeProjection(3, 5)
    for _ in range(200):
        G = rng.normal(size=(4, 3))
        u0 = rng.uniform(-0.5, 0.5, 3)  # a feasible point
        h = G @ u0 + rng.uniform(0, 1, 4)
        lo, hi = -np.ones(3), np.ones(3)
        u_ref = rng.uniform(-3, 3, 3)
        res = proj.solve(u_ref, G, h, lo, hi, np.zeros(3))
        assert res.status == "solved"
        assert np.all(G @ res.u <= h + 1e-6)
        assert np.all(res.u >= lo - 1e-12) and np.all(res.u <= hi + 1e-12)
        # optimality against a brute-force check on random feasible points
        pts = rng.uniform(-1, 1, (400, 3))
        feas = pts[np.all(pts @ G.T <= h, axis=1)]
        if len(feas):
            assert np.linalg.norm(res.u - u_ref) <= np.linalg.norm(feas - u_ref, axis=1).min() + 1e-5


def test_infeasible_qp_falls_back_without_nan():
    proj = SafeProjection(2, 3)
    G = np.array([[1.0, 0.0], [-1.0, 0.0]])
    h = np.array([-1.0, -1.0])  # u0 ≤ −1 and u0 ≥ 1: empty
    res = proj.solve(np.array([0.3, 0.2]), G, h, -2 * np.ones(2), 2 * np.ones(2), np.zeros(2))
    assert res.status == "fallback"
    assert np.all(np.isfinite(res.u)) and np.all(np.abs(res.u) <= 2)


def _violation(G, h, u):
    return float(np.sum(np.maximum(G @ u - h, 0.0) ** 2))


def _least_violation(G, h, lo, hi, starts):
    """min over the box of ‖(G u − h)⁺‖² (convex and C¹), by L-BFGS-B from several starts."""
    from scipy.optimize import minimize

    def f(u):
        r = np.maximum(G @ u - h, 0.0)
        return r @ r, 2.0 * G.T @ r

    return min(minimize(f, np.clip(x0, lo, hi), jac=True, bounds=list(zip(lo, hi)), method="L-BFGS-B",
                        options=dict(ftol=1e-15, gtol=1e-12, maxiter=2000)).fun for x0 in starts)


@pytest.fixture(scope="module")
def shield_problems():
    """``(u_ref, G, h, lo, hi)`` of active states of the 6-DOF shield, by kind, and its number of rows.

    Two hands lunging at the arm, a random reference. Kinds: ``"fallback"`` (at least 30 states)
    and ``"qp"`` (solved, and not by the box projection: eq. 14 with active rows).
    """
    import gymnasium as gym

    import agents
    from shields import SafeSetShield
    from shields.joint_limits import joint_limit_interval

    env = SafeSetShield(gym.make("rsis/NeutralHold-v0", human=agents.make_human(
        "approach", hand="both", approach_time=1.0, retreat_time=1.0)))
    scale = env.unwrapped.action_scale
    problems: dict[str, list] = {"fallback": [], "qp": []}
    for episode in range(20):
        env.reset(seed=episode)
        env.action_space.seed(episode)
        for _ in range(200):
            view, action = env.unwrapped.controller_view(), env.action_space.sample()
            _, diag = env.algorithm.filter(view, action * scale)
            kind = "fallback" if diag.status == "fallback" else "qp" if diag.path in ("active set", "osqp") else None
            if kind:
                lo, hi = joint_limit_interval(view.q, view.dq, env.algorithm._braking_limits(view.control_dt), view.control_dt)
                problems[kind].append((action * scale, *diag.constraint, lo, hi))
            *_, term, trunc, _ = env.step(action)
            if term or trunc:
                break
        if len(problems["fallback"]) >= 60:
            break
    assert len(problems["fallback"]) >= 30 and len(problems["qp"]) >= 20
    return problems, env.algorithm._projection.m


def test_fallback_reaches_the_least_violation_on_shield_states(shield_problems):
    # The fallback's violation ‖(G u − h)⁺‖² is the smallest the box allows: to 1 % (or 1e-6, an
    # overshoot of 0.001 m²) on at least 95 % of the states, to 20 % (or 1e-4, an overshoot of
    # 0.01 m²) on all. Where it is off, the finite slack weight traded a small violation for
    # distance to u_ref (the permissive index's violations are small, so the absolute term).
    problems, m = shield_problems[0]["fallback"], shield_problems[1]
    nv = problems[0][0].shape[0]
    proj = SafeProjection(nv, m)
    ratios, paths, gaps = [], [], []
    for u_ref, G, h, lo, hi in problems:
        res = proj.solve(u_ref, G, h, lo, hi, np.zeros(nv))
        assert res.status == "fallback" and np.all(res.u >= lo) and np.all(res.u <= hi)
        paths.append(res.path)
        best = _least_violation(G, h, lo, hi, [res.u, u_ref, np.zeros(nv), lo, hi])
        violation = _violation(G, h, res.u)
        assert violation <= 1.2 * best + 1e-4  # ‖overshoot‖ within ~0.01 m² where it is tiny anyway
        ratios.append(violation <= 1.01 * best + 1e-6)
        gaps.append((violation, best))
    assert np.mean(ratios) >= 0.95, sorted(gaps, key=lambda g: g[0] - g[1])[-8:]
    # The penalty-form start is the slack QP's minimiser and its KKT test passes: OSQP is not
    # called (measured: certified on every fallback state of the benchmark).
    assert np.mean(np.array(paths) == "slack certificate") >= 0.9


def _slack_qp_reference(u_ref, G, h, lo, hi, w):
    """The fallback's slack QP (Q = I) by a fresh OSQP at eps 1e-10 with polishing: its ``u``."""
    import osqp
    import scipy.sparse as sp

    k, nv = G.shape
    P = sp.block_diag([sp.eye(nv), w * sp.eye(k)], format="csc")
    A = sp.csc_matrix(np.block([[G, -np.eye(k)], [np.zeros((k, nv)), np.eye(k)], [np.eye(nv), np.zeros((nv, k))]]))
    qp = osqp.OSQP()
    qp.setup(sp.triu(P, format="csc"), np.concatenate([-u_ref, np.zeros(k)]), A,
             np.concatenate([np.full(k, -np.inf), np.zeros(k), lo]), np.concatenate([h, np.full(k, np.inf), hi]),
             eps_abs=1e-10, eps_rel=1e-10, polishing=True, max_iter=100000, verbose=False)
    result = qp.solve(raise_error=True)
    assert result.info.status == "solved"
    return result.x[:nv]


def _penalty_minimiser_by_enumeration(u_ref, G, h, lo, hi, w):
    """The slack QP's ``u`` (Q = I) by enumerating the pieces of ``F = ½‖u − u_ref‖² + ½w‖(Gu − h)⁺‖²``.

    For every set of violated rows and every joint at ``lo``, at ``hi`` or free, the stationary
    point of that quadratic piece; the minimiser is one of them, and every other one inside the
    box costs at least as much, so it is the in-box candidate of least ``F``. (OSQP from a cold
    start does not solve these badly scaled problems: it stops at max_iter or reports them
    infeasible.)
    """
    import itertools

    k, nv = G.shape

    def cost(u):
        r = np.maximum(G @ u - h, 0.0)
        return 0.5 * (u - u_ref) @ (u - u_ref) + 0.5 * w * r @ r

    best, best_cost = None, np.inf
    for rows in itertools.product([False, True], repeat=k):
        Gs, hs = G[list(rows)], h[list(rows)]
        H, b = np.eye(nv) + w * Gs.T @ Gs, u_ref + w * Gs.T @ hs
        for held in itertools.product([0, 1, 2], repeat=nv):  # 0 free, 1 at lo, 2 at hi
            u = np.where(np.array(held) == 1, lo, hi)
            free = np.array(held) == 0
            if free.any():
                u[free] = np.linalg.solve(H[np.ix_(free, free)], b[free] - H[np.ix_(free, ~free)] @ u[~free])
            if np.all(u >= lo - 1e-12) and np.all(u <= hi + 1e-12) and cost(np.clip(u, lo, hi)) < best_cost:
                best, best_cost = np.clip(u, lo, hi), cost(np.clip(u, lo, hi))
    return best


def _random_infeasible(rng, nv=4, k=5):
    """A random ``(u_ref, G, h, lo, hi)`` whose rows the box [−1, 1] cannot satisfy (usually)."""
    return rng.uniform(-2, 2, nv), rng.normal(size=(k, nv)), rng.normal(size=k) - 2.5, -np.ones(nv), np.ones(nv)


def test_certified_fallback_is_the_slack_qp_solution(shield_problems):
    # Where the KKT certificate replaces OSQP (module doc), u is the slack QP's solution: the
    # same u as a reference to 1e-7 rad/s² and the same violation ‖(G u − h)⁺‖². References: on
    # the shield's states a tightly solved, polished OSQP (measured: ≤ 7e-11 from the certified
    # u on the benchmark's 1026 fallback states); on random ones, enumeration of the pieces.
    problems, m = shield_problems[0]["fallback"], shield_problems[1]
    rng = np.random.default_rng(11)
    cases = [(SafeProjection(problems[0][0].shape[0], m), problems, _slack_qp_reference),
             (SafeProjection(3, 6), [_random_infeasible(rng, 3, 5) for _ in range(60)],
              _penalty_minimiser_by_enumeration)]
    for proj, batch, reference in cases:
        certified = 0
        for u_ref, G, h, lo, hi in batch:
            res = proj.solve(u_ref, G, h, lo, hi, np.zeros_like(u_ref))
            assert res.status == "fallback"
            if res.path != "slack certificate":
                continue
            certified += 1
            ref = reference(u_ref, G, h, lo, hi, proj._w)
            np.testing.assert_allclose(res.u, ref, rtol=0, atol=1e-7)
            assert abs(_violation(G, h, res.u) - _violation(G, h, ref)) <= 1e-9 * (1.0 + _violation(G, h, ref))
        assert certified >= 0.9 * len(batch)


def _qp_reference(u_ref, G, h, lo, hi, Q):
    """Eq. (14) by a fresh OSQP at eps 1e-10 with polishing (unit rows): its ``u``."""
    import osqp
    import scipy.sparse as sp

    # Rows that no u in the box can reach are dropped (they cannot be active; their huge bounds
    # only slow OSQP down at eps 1e-10).
    reach = np.maximum(G, 0) @ hi + np.minimum(G, 0) @ lo
    G, h = G[reach > h - 1e-9], h[reach > h - 1e-9]
    k, nv = G.shape
    norm = np.linalg.norm(G, axis=1)
    qp = osqp.OSQP()
    qp.setup(sp.triu(sp.csc_matrix(Q), format="csc"), -Q @ u_ref, sp.csc_matrix(np.vstack([G / norm[:, None],
             np.eye(nv)])), np.concatenate([np.full(k, -np.inf), lo]), np.concatenate([h / norm, hi]),
             eps_abs=1e-10, eps_rel=1e-10, polishing=True, max_iter=100000, verbose=False)
    result = qp.solve(raise_error=True)
    assert result.info.status == "solved" and result.info.status_polish == 1
    return result.x


def test_active_set_solution_is_the_qp_solution(shield_problems):
    # Where the active set of the penalty start gives a KKT-certified solution of eq. (14)
    # (module doc), it is the QP's solution: OSQP's, tightly solved and polished, to 1e-7 rad/s²
    # (measured: ≤ 7e-14 on the benchmark's states). Shield states (Q = I) and random ones with
    # a coupled Q; where the certificate fails, OSQP's solution is returned instead.
    problems, m = shield_problems[0]["qp"], shield_problems[1]
    rng = np.random.default_rng(2)
    random_problems = []
    for _ in range(100):
        G, u0 = rng.normal(size=(4, 3)), rng.uniform(-0.5, 0.5, 3)
        random_problems.append((rng.uniform(-3, 3, 3), G, G @ u0 + rng.uniform(0, 1, 4), -np.ones(3), np.ones(3)))
    B = rng.normal(size=(3, 3))
    cases = [(np.eye(problems[0][0].shape[0]), m, problems), (B @ B.T + 0.5 * np.eye(3), 5, random_problems)]
    for Q, rows, batch in cases:
        proj = SafeProjection(len(Q), rows, Q=Q)
        paths = []
        for u_ref, G, h, lo, hi in batch:
            res = proj.solve(u_ref, G, h, lo, hi, np.zeros_like(u_ref))
            assert res.status == "solved"
            paths.append(res.path)
            if res.path == "active set":
                np.testing.assert_allclose(res.u, _qp_reference(u_ref, G, h, lo, hi, Q), rtol=0, atol=1e-7)
                assert np.all(G @ res.u <= h + 1e-9) and np.all(res.u >= lo) and np.all(res.u <= hi)
            else:
                assert res.path in ("osqp", "box projection")
        assert paths.count("active set") >= 0.8 * (paths.count("active set") + paths.count("osqp")), paths


def test_active_set_is_refused_unless_its_kkt_conditions_hold():
    # min ½‖u − u_ref‖² on the box [−5, 5]² and the row u₀ ≤ 1, from different starts: only the
    # right active set is accepted, and a refused one leaves the start as it was.
    from shields._certificates import CERTIFICATE as _CERTIFICATE
    from shields._certificates import active_set_solution as _active_set_solution

    G, h, lo, hi = np.array([[1.0, 0.0]]), np.array([1.0]), -5 * np.ones(2), 5 * np.ones(2)

    def attempt(u_ref, start):
        x = np.array(start, dtype=float)
        ok = _active_set_solution(np.eye(2), np.array(u_ref, float), G, h, G, h, lo, hi, 1e-6, _CERTIFICATE, x)
        return ok, x

    ok, x = attempt([2.0, 3.0], [1.0 + 1e-9, 3.0])  # the row is active with λ = 1
    assert ok
    np.testing.assert_array_equal(x, [1.0, 3.0])
    ok, x = attempt([2.0, 3.0], [0.5, 3.0])  # row taken as inactive: u = u_ref violates it
    assert not ok
    np.testing.assert_array_equal(x, [0.5, 3.0])
    assert not attempt([0.0, 0.0], [1.5, 0.0])[0]  # row taken as active: λ = −1 < 0
    assert not attempt([0.0, 0.0], [0.0, 5.0])[0]  # joint 1 held at hi, but its gradient pulls it in
    assert not attempt([0.0, 9.0], [0.0, 3.0])[0]  # joint 1 taken as free: u₁ = 9 leaves the box
    ok, x = attempt([0.0, 9.0], [0.0, 6.0])  # a start outside the box holds the joint at its bound
    assert ok
    np.testing.assert_array_equal(x, [0.0, 5.0])


def test_uncertified_fallback_is_solved_by_osqp(monkeypatch):
    # With a certificate that never passes, the slack QP goes to OSQP as before, from the same
    # start, and OSQP's solution is the certified one (within OSQP's eps).
    from shields import projection

    rng = np.random.default_rng(4)
    problems = [_random_infeasible(rng) for _ in range(30)]
    certified = [SafeProjection(4, 6).solve(*p, np.zeros(4)) for p in problems]
    monkeypatch.setattr(projection, "CERTIFICATE", -1.0)
    proj = SafeProjection(4, 6)
    for p, cert in zip(problems, certified):
        res = proj.solve(*p, np.zeros(4))
        assert cert.path == "slack certificate" and res.path == "slack osqp"
        assert res.status == "fallback" and res.osqp_status == cert.osqp_status
        np.testing.assert_allclose(res.u, cert.u, atol=1e-4)


def test_kkt_certificate_rejects_points_that_are_not_the_minimiser():
    from shields._certificates import kkt_certified as _kkt_certified
    from shields._penalty import penalty_newton as _penalty_newton

    rng = np.random.default_rng(8)
    w, Q = 1e7, np.eye(4)
    for _ in range(20):
        u_ref, G, h, lo, hi = _random_infeasible(rng)
        u = _penalty_newton(Q, u_ref, G, h, lo, hi, w)
        assert _kkt_certified(Q, u_ref, G, h, lo, hi, w, u, 1e-9)
        free = np.flatnonzero((u > lo) & (u < hi))
        if len(free):  # moved off the minimiser along a free joint
            moved = u.copy()
            moved[free[0]] += 1e-5 if moved[free[0]] < 0 else -1e-5
            assert not _kkt_certified(Q, u_ref, G, h, lo, hi, w, moved, 1e-9)
        held = np.flatnonzero(u == hi)
        if len(held):  # a joint at a bound its gradient does not push against
            wrong_hi = hi.copy()
            wrong_hi[held[0]] += 1.0
            assert not _kkt_certified(Q, u_ref, G, h, lo, wrong_hi, w, u, 1e-9)
        outside = u.copy()
        outside[0] = hi[0] + 1e-9
        assert not _kkt_certified(Q, u_ref, G, h, lo, hi, w, outside, 1e-9)
        nan = u.copy()
        nan[1] = np.nan
        assert not _kkt_certified(Q, u_ref, G, h, lo, hi, w, nan, 1e-9)


def test_penalty_newton_finds_the_penalty_minimum():
    # The warm start of both workspaces: the minimiser of ½‖u − u_ref‖²_Q + ½w‖(Gu − h)⁺‖² over
    # the box, against L-BFGS-B on the same (C¹, convex) function.
    from scipy.optimize import minimize

    from shields._penalty import penalty_newton as _penalty_newton

    rng = np.random.default_rng(5)
    for _ in range(40):
        nv, k = 4, 5
        Q = np.diag(rng.uniform(0.5, 2.0, nv))
        G, h = rng.normal(size=(k, nv)), rng.normal(size=k)
        lo, hi = -np.ones(nv), np.ones(nv)
        u_ref, w = rng.uniform(-3, 3, nv), 1e3

        def f(u):
            r = np.maximum(G @ u - h, 0.0)
            return 0.5 * (u - u_ref) @ Q @ (u - u_ref) + 0.5 * w * r @ r, Q @ (u - u_ref) + w * G.T @ r

        u = _penalty_newton(Q, u_ref, G, h, lo, hi, w)
        ref = minimize(f, np.clip(u_ref, lo, hi), jac=True, bounds=list(zip(lo, hi)), method="L-BFGS-B",
                       options=dict(ftol=1e-15, gtol=1e-10, maxiter=5000))
        assert np.all(u >= lo) and np.all(u <= hi)
        assert f(u)[0] <= ref.fun + 1e-9 * (1.0 + abs(ref.fun))


def test_penalty_newton_does_not_stall_next_to_a_bound():
    # With exact activity the Newton step left u at [−1, 0.251] here: joint 0 a hair inside its
    # bound got a Newton component through it, the projection cancelled it, and what was left did
    # not descend. With Bertsekas' ε-active set it ends on the minimiser, which the certificate
    # accepts.
    from shields._certificates import kkt_certified as _kkt_certified
    from shields._penalty import penalty_newton as _penalty_newton

    u_ref, G, h = np.array([1.3, -0.4]), np.array([[1.1, 3.2], [-0.2, -0.8]]), np.array([-1.5, -1.5])
    lo, hi, w, Q = -np.ones(2), np.ones(2), 1e3, np.eye(2)
    u = _penalty_newton(Q, u_ref, G, h, lo, hi, w)
    assert _kkt_certified(Q, u_ref, G, h, lo, hi, w, u, 1e-12)
    np.testing.assert_allclose(u, _penalty_minimiser_by_enumeration(u_ref, G, h, lo, hi, w), atol=1e-9)


def test_box_projection_is_returned_only_when_it_is_the_solution():
    # u_ref outside the box, its clipped value inside G u ≤ h: with a diagonal Q that clipped
    # value is the projection (no OSQP call); with a coupled Q it is not, and OSQP's is better.
    G, h = np.array([[1.0, 1.0]]), np.array([10.0])
    lo, hi, u_ref = -np.ones(2), np.ones(2), np.array([3.0, 0.0])
    res = SafeProjection(2, 2, Q=np.array([1.0, 4.0])).solve(u_ref, G, h, lo, hi, np.zeros(2))
    assert res.status == "solved" and res.osqp_status == "box projection"
    np.testing.assert_array_equal(res.u, [1.0, 0.0])
    Q = np.array([[1.0, 0.9], [0.9, 1.0]])
    res = SafeProjection(2, 2, Q=Q).solve(u_ref, G, h, lo, hi, np.zeros(2))
    assert res.status == "solved" and res.osqp_status != "box projection"
    cost = lambda u: (u - u_ref) @ Q @ (u - u_ref)  # noqa: E731
    assert cost(res.u) < cost(np.array([1.0, 0.0])) - 1e-3
    assert np.all(res.u >= lo - 1e-9) and np.all(res.u <= hi + 1e-9)


def test_fallback_is_never_worse_than_braking():
    # Badly scaled random infeasible problems (where ADMM may stop at max_iter): the fallback is
    # finite, in the box, and violates U_S at most as much as braking does.
    rng = np.random.default_rng(3)
    proj = SafeProjection(4, 6)
    lo, hi = -np.ones(4), np.ones(4)
    for _ in range(50):
        G = rng.normal(size=(5, 4))
        h = rng.normal(size=5) - 2.5
        brake = rng.uniform(-1, 1, 4)
        res = proj.solve(rng.uniform(-2, 2, 4), G, h, lo, hi, brake)
        assert res.status == "fallback"
        assert np.all(np.isfinite(res.u)) and np.all(res.u >= lo) and np.all(res.u <= hi)
        assert _violation(G, h, res.u) <= _violation(G, h, brake) + 1e-12


def _view(robot, p, v=(0.0, 0.0, 0.0), dt=0.05):
    human = HumanEstimate(("h",), np.array([p], float), np.array([v], float), np.array([0.05]), np.zeros(1))
    return ControllerView(np.zeros(robot.nq), np.zeros(robot.nq), human, HumanBounds(max_speed=1.0, max_acceleration=4.0), dt)


@pytest.fixture(scope="module")
def shield():
    return SafeSetAlgorithm(RobotModel.load("planar2link"), d_min=0.1)


def test_inactive_returns_u_ref(shield):
    u_ref = np.array([1.0, -2.0])
    u, diag = shield.filter(_view(shield.robot, [5.0, 5.0, 0.0]), u_ref)
    assert diag.status == "inactive" and not diag.active
    np.testing.assert_array_equal(u, u_ref)
    assert diag.correction == 0.0


def test_active_modifies_and_respects_U_S(shield):
    # hand just above link 2, approaching; reference pushes the arm into it
    u_ref = np.array([8.0, 8.0])
    u, diag = shield.filter(_view(shield.robot, [1.5, 0.45, 0.0], [0.0, -1.0, 0.0]), u_ref)
    assert diag.active and diag.status in ("solved", "fallback")
    G, h = diag.constraint
    if diag.status == "solved":
        assert np.all(G @ u <= h + 1e-6)
    assert np.all(np.abs(u) <= shield.robot.limits.acceleration + 1e-9)
    assert diag.correction > 0


def test_hopeless_state_reports_fallback(shield):
    # hand overlapping link 1 and closing fast: θ̈1 moves that point at most 0.7 m · 15 rad/s², too
    # little to turn the approach around within one period, so no u in Ω satisfies U_S
    u, diag = shield.filter(_view(shield.robot, [0.7, 0.05, 0.0], [0.0, -1.0, 0.0]), np.zeros(2))
    assert diag.status in ("fallback", "stop")  # the certified stop refuses the fallback here: it brakes
    assert np.all(np.isfinite(u))
    free = SafeSetAlgorithm(shield.robot, d_min=shield.params.d_min, stop=False)
    u, diag = free.filter(_view(shield.robot, [0.7, 0.05, 0.0], [0.0, -1.0, 0.0]), np.zeros(2))
    assert diag.status == "fallback"


@pytest.mark.parametrize(
    "u_ref", [np.array([np.nan, 0.0]), np.array([np.inf, 0.0]), np.zeros(3), np.zeros((2, 1)), "ab"]
)
def test_bad_u_ref_raises(shield, u_ref):
    with pytest.raises(ShieldInputError, match=r"shape \(2,\)|finite"):
        shield.filter(_view(shield.robot, [5.0, 5.0, 0.0]), u_ref)


def test_bad_human_estimate_brakes(shield):
    """Fail closed: a NaN in the human estimate makes the shield brake, never pass u_ref through."""
    u, diag = shield.filter(_view(shield.robot, [np.nan, 5.0, 0.0]), np.ones(2))
    assert diag.status == "stop" and "bad human estimate" in diag.path
    assert np.all(u == 0.0)  # the arm of _view is at rest: braking holds it


def test_bad_Q_raises():
    with pytest.raises(ShieldInputError, match="positive definite"):
        SafeProjection(2, 2, Q=np.array([1.0, -1.0]))
