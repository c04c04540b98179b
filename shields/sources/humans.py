"""Rows of ``U_S`` for the humans: the obstacle hands and the other hands (every hand in the shield's view).

* **Obstacle hands** (``view.human``): the sampled set of safe control of
  :mod:`shields.safe_set` for every guarded capsule (:mod:`shields.keep_out`) × hand pair, at
  the current state and, with ``ShieldParams.lookahead``, again at the closest points of the
  state the linearisation input reaches at the next sample (the current closest point's
  extrapolation misses a capsule end that turns towards the hand within the period).
* **Other hands** (``view.others``: the hand the task hands over to, e.g. PlanarReach's and
  PickPlace's left hand): every part but the tool keeps ``d_min`` from them with the same rows
  but a tighter index (``D = (d_min + GOAL_D_OFFSET)²``, ``k_φ = GOAL_K_PHI``, ``η = GOAL_ETA``)
  and the hand taken to keep its current velocity over the period: the robot works next to this
  hand, which hands over rather than lunges; against a lunge, or a ram, the certified stop (which
  grows every hand's reachable set at the bounds) keeps contact to a robot at standstill. The tool
  (the capsules of the last joint, and a carried payload) may approach them, at a robot-side
  approach speed at the next sample of at most
  ``v_tool + √(2 a_tool d)`` (it can slow down to ``v_tool`` within the distance ``d`` left):
  the row ``−nᵀ(ċ + (J u + H) t_s) ≤ v_tool + √(2 a_tool d)``.
"""

from __future__ import annotations

import numpy as np

from shields._jit import kernel
from shields._scalars import Scalar
from shields.sources.base import SourceRows, Step

#: Robot-side speed at which the tool may meet a hand it hands over to [m/s] (ISO 10218-1's
#: reduced speed, 250 mm/s).
TOOL_SPEED = 0.25
#: Deceleration [m/s²] with which the tool's approach speed must be able to fall to
#: :data:`TOOL_SPEED` within the distance left.
TOOL_DECELERATION = 2.0
#: Index constants for the other hands' rows (module doc) [m], [s·m].
GOAL_D_OFFSET = 0.02
GOAL_K_PHI = 0.1
#: ``η`` of the other hands' index [m²/s].
GOAL_ETA = 0.02


class HumanSource:
    """The humans as a constraint source (module doc).

    Args:
        others: also guard the other hands (``view.others``); ``False`` guards the obstacle hands
            only, as the paper's SSA does (the certified stop still sees every hand).
    """

    name = "humans"

    def __init__(self, others: bool = True):
        self.others = bool(others)

    def bind(self, shield) -> None:
        """Guarded capsules: the moving ones, and the tool's among them."""
        self.shield = shield
        robot = shield.robot
        moving = [i for i, n in enumerate(robot.capsule_names) if n not in robot.static_capsules]
        last = robot.nq  # Pinocchio index of the last joint
        tool = [i for i in moving if robot.capsule_joints[i] == last]
        body = [i for i in moving if i not in tool]
        self._moving = np.array(moving, dtype=np.int64)
        self._moving_payload = np.array(moving + [robot.n_capsules], dtype=np.int64)
        self._body = np.array(body, dtype=np.int64)
        self._tool = np.array(tool, dtype=np.int64)
        self._tool_payload = np.array(tool + [robot.n_capsules], dtype=np.int64)
        parts = int(shield.params.max_parts)
        per_state = (len(moving) + 1) * parts
        self._max = per_state * (2 if shield.params.lookahead else 1) + (len(body) + len(tool) + 1) * parts

    def max_rows(self) -> int:
        """Rows for every guarded pair (module doc)."""
        return self._max

    def rows(self, step: Step) -> SourceRows | None:
        """Rows of the obstacle hands, then of the other hands."""
        from shields.core import _sampled_constraint  # the build kernels live with the shield

        shield, view = self.shield, step.view
        blocks_G, blocks_h = [], []
        phi_max, d_min_seen = -np.inf, np.inf
        human = view.human
        if len(human.radius):
            capsules = self._moving if view.payload is None else self._moving_payload
            hands = step.hands
            scalars = shield._scalars(view, step.sweep)
            centre, radius = step.velocity_set
            rest = (step.u_ref, step.lo, step.hi, centre, radius)
            G, h, phi_max, d_min_seen = _sampled_constraint(
                *(step.robot_args + (capsules,) + hands + (scalars,) + rest + (True,)))
            blocks_G.append(G)
            blocks_h.append(h)
            if shield.params.lookahead and len(h):
                ahead = shield._robot_args_ahead(step)
                G1, h1, _, _ = _sampled_constraint(*(ahead + (capsules,) + hands + (scalars,) + rest + (False,)))
                blocks_G.append(G1)
                blocks_h.append(h1)
        if self.others and step.others is not None:
            hands = step.others
            scalars = shield._scalars(view, step.sweep).copy()
            scalars[Scalar.D], scalars[Scalar.K_PHI] = (shield.params.d_min + GOAL_D_OFFSET) ** 2, GOAL_K_PHI
            scalars[Scalar.ETA] = GOAL_ETA
            hands = (*hands[:4], np.zeros(len(hands[2])), hands[5])  # a_max = 0: the hand keeps its velocity
            none = shield._no_set
            rest = (step.u_ref, step.lo, step.hi, none[0], none[1])
            if len(self._body):
                G, h, phi, dist = _sampled_constraint(
                    *(step.robot_args + (self._body,) + hands + (scalars,) + rest + (True,)))
                blocks_G.append(G)
                blocks_h.append(h)
                phi_max, d_min_seen = max(phi_max, phi), min(d_min_seen, dist)
            tool = self._tool if view.payload is None else self._tool_payload
            if len(tool):
                from shields.core import _guarded_pairs

                _, t = _guarded_pairs(*(step.robot_args + (tool,) + hands[:3] + (scalars,)))
                G, h = _tool_rows(t.n_jacobian, t.n_drift, t.d, t.d_dot, t.approach, step.dt, TOOL_SPEED,
                                  TOOL_DECELERATION)
                blocks_G.append(G)
                blocks_h.append(h)
        if not blocks_G:
            return None
        G = blocks_G[0] if len(blocks_G) == 1 else np.concatenate(blocks_G)
        h = blocks_h[0] if len(blocks_h) == 1 else np.concatenate(blocks_h)
        return SourceRows(G, h, float(phi_max), float(d_min_seen))


@kernel
def _tool_rows(n_jac, n_drift, d, d_dot, approach, dt, v_tool, a_tool):  # pragma: no cover - compiled
    """``−nᵀ(ċ + (J u + H) t_s) ≤ v_tool + √(2 a_tool max(d, 0))`` per pair (module doc)."""
    P, nv = n_jac.shape
    G = np.empty((P, nv))
    h = np.empty(P)
    for i in range(P):
        r_dot = d_dot[i] + approach[i]  # nᵀċ: the robot point's speed away from the hand
        for j in range(nv):
            G[i, j] = -dt * n_jac[i, j]
        h[i] = v_tool + np.sqrt(2.0 * a_tool * max(d[i], 0.0)) + r_dot + dt * n_drift[i]
    return G, h
