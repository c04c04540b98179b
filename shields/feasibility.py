"""The paper's feasibility condition (Section IV-B/D) as a user-callable check.

The safe set is invariant only if the robot can always make φ decrease on its boundary:
``min_{u ∈ Ω} φ̇ < 0`` whenever ``φ = 0``, for every human motion within the bounds.
:func:`check_feasibility` samples two families of states.

**Rest states** (the paper's statement, Section IV-D: "for φ = 0 and c being the robot end
point", the human kept away from the base, the robot away from singular points):

* a configuration ``θ`` uniformly in Γ, the robot at rest (``θ̇ = 0``);
* a direction ``n = (c − p_r)/ρ`` in the end point's reachable task space with the hand beyond
  the tip (so the tip is the closest point), with the robot's acceleration capability in that direction
  ``Σ_i |nᵀJ_c e_i| ū_i ≥ min_capability`` (states below it are the near-singular ones the
  paper excludes; their fraction is reported);
* a hand on the ``φ = 0`` level set, approaching at the maximum speed: ``ḋ = −v_max``,
  ``d = √(D + k_φ v_max)``;

and evaluates both the continuous condition ``min_Ω φ̇ < −η_R`` (eq. 12–13, worst ``p̈``) and
the sampled one: the next-sample row of :func:`shields.safe_set.sampled_set_of_safe_control`
is satisfiable inside Ω on the level set ``φ = 0``. :attr:`FeasibilityReport.feasible`, and the
:class:`ShieldConfigError` when it fails, judge the condition of the set the shield runs
(``ShieldParams.discretization``): the sampled condition for ``"sampled"`` (the default: its rows
are what keeps φ ≤ 0 on the sampled loop; the continuous-time rows are never evaluated), the
continuous one for ``"paper"``. Both numbers are always reported.

**Moving states** (``moving=True``, the states a running shield meets):

* ``θ`` uniformly in Γ and ``θ̇`` uniformly in ``[−s θ̇̄, s θ̇̄]`` (``s = speed_fraction``)
  restricted to the *viable* velocities, those from which braking at ``ū`` stops before the
  position limits (``θ̇ ≤ √(2ū(θ̄ − θ))`` and symmetrically; the invariant that
  :mod:`shields.joint_limits` keeps, so a running shield meets no other states);
* ``hands`` hands, each drawn uniformly in the bounds' workspace box outside the keep-out
  cylinder, then moved along the normal of its closest guarded capsule pair onto that pair's
  ``φ = 0`` level set, ``d = √(D − k_φ ḋ)``, with a velocity of approach speed ``nᵀṗ_r``
  uniform in ``[0, v_max]`` and a random tangential part within ``‖ṗ_r‖ ≤ v_max``. A draw is
  rejected (and counted) if the placed hand leaves the workspace or enters the keep-out
  cylinder, if another pair then has ``φ > 0`` (the state is outside the safe set), or if a
  pair is closer than ``d_min`` (unreachable from the safe set: φ ≤ 0 keeps ``d ≥ d_min``);
* the guarded capsules are the shield's: the moving capsules clipped to the part a hand can
  reach (:func:`shields.keep_out.clip_to_reachable` with clearance
  ``d_min + r_hand + keep_out_margin``).

For every moving state, the sampled row of *every* guarded pair is built
(:func:`shields.safe_set.sampled_set_of_safe_control`), each linearised at its own threshold —
the row is the tangent of the concave next-sample φ₁, so it is exact there and conservative
elsewhere; Newton steps from ``u = 0`` find it (to 1e-12, at most :data:`NEWTON_STEPS`) — and
intersected with the joint-limit interval Γ ∩ Ω of :func:`shields.joint_limits.joint_limit_interval`.
The state is infeasible when no ``u`` satisfies all rows inside the interval: the LP ``t* = min_{u ∈ [lo, hi]} max_i
(G_i u − h_i)`` (solved with DAQP, a dependency of the shield) has ``t* > 0``. ``t*`` is in
m²: the least predicted next-sample overshoot of φ over ``−η_R t_s`` that any admissible input
achieves. Per pair, the same test on one row alone has the closed form
``Σ_j min(G_ij lo_j, G_ij hi_j) − h_i``.

The moving-state fractions are reported, not enforced (``max_infeasible_fraction`` opts in): for
the shipped arms under the shipped bounds they are far from zero whatever the parameters — points
near the base that cannot out-accelerate a hand, and the drift of a fast arm
(``scripts/feasibility_sweep.py``; the measurements are summarised with ``shields.config.DEFAULTS``).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field, replace

import numpy as np

from rsis_gym.robot import Kinematics, RobotModel
from rsis_gym.state import HumanBounds, HumanEstimate
from shields.config import ShieldParams, default_params
from shields.exceptions import ShieldConfigError
from shields.joint_limits import joint_limit_interval
from shields.keep_out import clip_to_reachable
from shields.safe_set import Constraint, sampled_set_of_safe_control, set_of_safe_control
from shields.safety_index import SafetyIndex, safety_index

#: Slack [m²] above which a row set counts as unsatisfiable (round-off of the LP and the rows).
SLACK_TOLERANCE = 1e-9


@dataclass(frozen=True)
class MovingState:
    """One sampled moving state, its rows and whether a safe input exists (:func:`sample_moving_states`).

    Attributes:
        draw: index of the random draw this state came from; with the same seed, draw ``k`` is the
            same configuration, velocity, hand direction and approach under any parameters.
        q: joint positions [rad], ``(nv,)``.
        dq: joint velocities [rad/s], ``(nv,)``.
        hand_position: ``(hands, 3)`` hand centres [m].
        hand_velocity: ``(hands, 3)`` hand velocities [m/s].
        level_set_rows: per hand, the row of the pair that was put on ``φ = 0``.
        capability: per hand, ``Σ_i |nᵀJ_c e_i| ū_i`` of that pair [m/s²].
        rows: the sampled rows ``G u ≤ h`` of every guarded pair (capsule-major over hands).
        row_capsules: capsule name of each row.
        row_parts: hand of each row.
        phi: ``φ`` of each row's pair [m²] (``≤ 0``; ``0`` at ``level_set_rows``).
        distance: surface distance ``d`` of each row's pair [m] (``≥ d_min``).
        row_slack: each row's slack on its own, ``min_{u ∈ [lo, hi]} G_i u − h_i`` [m²].
        lo: lower end of the joint-limit interval Γ ∩ Ω [rad/s²].
        hi: upper end [rad/s²].
        slack: ``t* = min_{u ∈ [lo, hi]} max_i (G_i u − h_i)`` [m²]; ``> 0``: no safe input.
        u: a minimiser of ``max_i (G_i u − h_i)`` in ``[lo, hi]`` (a safe input when ``slack ≤ 0``).
    """

    draw: int
    q: np.ndarray
    dq: np.ndarray
    hand_position: np.ndarray
    hand_velocity: np.ndarray
    level_set_rows: tuple[int, ...]
    capability: np.ndarray
    rows: Constraint
    row_capsules: tuple[str, ...]
    row_parts: tuple[int, ...]
    phi: np.ndarray
    distance: np.ndarray
    row_slack: np.ndarray
    lo: np.ndarray
    hi: np.ndarray
    slack: float
    u: np.ndarray

    @property
    def infeasible(self) -> bool:
        """No input in Γ ∩ Ω satisfies every row (``slack`` above :data:`SLACK_TOLERANCE`)."""
        return self.slack > SLACK_TOLERANCE

    @property
    def level_set_capsule(self) -> tuple[str, ...]:
        """Per hand, the capsule whose pair was put on ``φ = 0``."""
        return tuple(self.row_capsules[i] for i in self.level_set_rows)

    @property
    def pair(self) -> tuple[str, int]:
        """``(capsule name, hand)`` of the row with the largest slack on its own."""
        k = int(np.argmax(self.row_slack))
        return self.row_capsules[k], self.row_parts[k]


@dataclass(frozen=True)
class FeasibilityReport:
    """Outcome of :func:`check_feasibility`.

    Rest states (the paper's condition; :attr:`feasible`):

    Attributes:
        worst_continuous: ``max over samples of (min_Ω φ̇ + η_R)`` [m²/s]; must be ``< 0``.
        worst_sampled: ``max over samples of (min_Ω L u − S)`` of the sampled row; must be ``≤ 0``.
        n_checked: samples evaluated.
        n_excluded: samples skipped as near-singular (capability below ``min_capability``).
        worst_q: configuration of the worst sample [rad].
        discretization: the set whose condition :attr:`feasible` judges (``"sampled"``: the
            sampled condition; ``"paper"``: the continuous one).

    Moving states (``moving=True``; zeros and ``None`` otherwise):

    Attributes:
        moving: moving states were sampled.
        speed_fraction: the sampled ``|θ̇|`` range as a fraction of the velocity limits.
        n_moving: moving states evaluated.
        n_rejected: draws rejected by the sampler (module doc).
        infeasible_fraction: fraction of the moving states where no input in Γ ∩ Ω satisfies
            all sampled rows jointly (``U_S ∩ Ω ∩ Γ = ∅``).
        n_capable: moving states whose level-set pairs all have the acceleration capability
            ``Σ_i |nᵀJ_c e_i| ū_i ≥ min_capability`` (the rest states' exclusion criterion; below
            it a point cannot out-accelerate the hand, whatever the parameters).
        capable_infeasible_fraction: :attr:`infeasible_fraction` among those ``n_capable``
            states (``0`` if there are none).
        pair_infeasible_fraction: fraction where some single row is unsatisfiable on its own
            (``≤ infeasible_fraction``).
        capsule_infeasible_fraction: per moving capsule, the fraction of the moving states in
            which one of its rows is unsatisfiable on its own.
        worst_slack: largest ``t*`` over the moving states [m²] (``> 0``: some state infeasible).
        worst_state: the moving state with that ``t*``.
    """

    worst_continuous: float
    worst_sampled: float
    n_checked: int
    n_excluded: int
    worst_q: np.ndarray
    discretization: str = "sampled"
    moving: bool = False
    speed_fraction: float = 0.0
    n_moving: int = 0
    n_rejected: int = 0
    infeasible_fraction: float = 0.0
    n_capable: int = 0
    capable_infeasible_fraction: float = 0.0
    pair_infeasible_fraction: float = 0.0
    capsule_infeasible_fraction: dict[str, float] = field(default_factory=dict)
    worst_slack: float = -math.inf
    worst_state: MovingState | None = None

    @property
    def feasible(self) -> bool:
        """The condition of :attr:`discretization` holds on every checked rest state."""
        if self.discretization == "paper":
            return self.worst_continuous < 0.0
        return self.worst_sampled <= 0.0

    @property
    def moving_feasible(self) -> bool:
        """A safe input exists in every sampled moving state (``True`` when none were sampled)."""
        return self.infeasible_fraction == 0.0


def check_feasibility(
    robot: RobotModel,
    bounds: HumanBounds,
    control_dt: float,
    params: ShieldParams | None = None,
    *,
    samples: int = 400,
    seed: int = 0,
    min_capability: float | None = None,
    part_radius: float = 0.05,
    raise_on_failure: bool = True,
    moving: bool = True,
    speed_fraction: float = 1.0,
    hands: int = 1,
    max_infeasible_fraction: float | None = None,
    keep_out_margin: float = 0.05,
    **overrides,
) -> FeasibilityReport:
    """Check ``min_{u∈Ω} φ̇ < 0`` at ``φ = 0`` under the human bounds (Section IV-B).

    Args:
        robot: the robot model.
        bounds: human-motion bounds (``v_max``, ``a_max``, workspace, keep-out cylinder).
        control_dt: control period ``t_s`` [s] for the sampled condition.
        params: shield parameters; ``None`` → the robot's defaults with ``overrides``.
        **overrides: :class:`ShieldParams` fields overriding the robot's defaults (``d_min``, …).
        samples: number of sampled rest states, and of moving states.
        seed: sampling seed.
        min_capability: exclude rest states whose tip acceleration capability along ``n`` is
            below this [m/s²] (and leave moving states whose level-set pair's capability is below
            it out of :attr:`FeasibilityReport.capable_infeasible_fraction`); ``None`` → ``2 a_max``.
        part_radius: radius of the sampled hands [m].
        raise_on_failure: raise instead of returning an infeasible report.
        moving: also sample moving states (module doc); ``False``: rest states only.
        speed_fraction: sampled ``|θ̇|`` up to this fraction of the velocity limits, in ``[0, 1]``.
        hands: hands per moving state, each on the level set of its closest pair.
        max_infeasible_fraction: with ``raise_on_failure``, also raise when the moving states'
            :attr:`FeasibilityReport.infeasible_fraction` exceeds this; ``None``: report only.
        keep_out_margin: clearance margin of the keep-out clipping [m]
            (``shields.core.SafeSetAlgorithm.keep_out_margin``).

    Raises:
        ShieldConfigError: an argument or parameter is invalid (the message names it), or the
            parameters fail the condition (above).
    """
    control_dt = _positive("control_dt", control_dt)
    samples = _count("samples", samples)
    hands = _count("hands", hands)
    part_radius = _positive("part_radius", part_radius, allow_zero=True)
    keep_out_margin = _positive("keep_out_margin", keep_out_margin, allow_zero=True)
    speed_fraction = _positive("speed_fraction", speed_fraction, allow_zero=True)
    if speed_fraction > 1.0:
        raise ShieldConfigError(f"speed_fraction must be in [0, 1], got {speed_fraction!r}")
    if min_capability is not None:
        min_capability = _positive("min_capability", min_capability, allow_zero=True)
    if max_infeasible_fraction is not None:
        max_infeasible_fraction = _positive("max_infeasible_fraction", max_infeasible_fraction, allow_zero=True)
    if not isinstance(bounds, HumanBounds):
        raise ShieldConfigError(f"bounds must be a HumanBounds, got {type(bounds).__name__}")
    _finite_params(params, overrides)
    p = (params if params is not None else default_params(robot.name, **overrides)).resolved()
    rng = np.random.default_rng(seed)
    a_max, v_max = bounds.max_acceleration, bounds.max_speed
    min_cap = 2.0 * a_max if min_capability is None else float(min_capability)
    worst_c, worst_s, worst_q, n_checked, n_excluded = _rest_states(
        robot, p, a_max, v_max, control_dt, samples, rng, min_cap, part_radius
    )
    if n_checked == 0:
        raise ShieldConfigError(f"no sampled state of {robot.name} reaches min_capability={min_cap} m/s²")
    report = FeasibilityReport(float(worst_c), float(worst_s), n_checked, n_excluded, worst_q, p.discretization)
    limits = f"v_max={v_max} m/s, a_max={a_max} m/s², t_s={control_dt} s"
    if raise_on_failure and not report.feasible:
        raise ShieldConfigError(_rest_failure(p, report, robot.name, limits))
    if moving:
        states, rejected = sample_moving_states(
            robot, bounds, control_dt, p, samples, rng, speed_fraction=speed_fraction, hands=hands,
            part_radius=part_radius, keep_out_margin=keep_out_margin,
        )
        report = _moving_report(report, robot, states, rejected, speed_fraction, min_cap)
    if (
        raise_on_failure
        and max_infeasible_fraction is not None
        and report.infeasible_fraction > max_infeasible_fraction
    ):
        raise ShieldConfigError(_moving_failure(p, report, max_infeasible_fraction, robot.name, limits))
    return report


def _rest_failure(p: ShieldParams, report: FeasibilityReport, robot: str, limits: str) -> str:
    """Why the rest states fail the condition: the parameters, the worst state and what to change."""
    condition = (f"min_Ω φ̇ + η = {report.worst_continuous:.4g} (must be < 0; discretization='paper')"
                 if p.discretization == "paper" else
                 f"sampled slack {report.worst_sampled:.4g} (must be ≤ 0; discretization='sampled')")
    return (
        f"shield parameters D={p.D:.4g} m², k_phi={p.k_phi:.4g}, eta={p.eta:.4g} are infeasible for "
        f"{robot} under {limits}: at θ={np.round(report.worst_q, 3)} {condition}. Increase k_phi or decrease D, eta or "
        "control_dt."
    )


def _moving_failure(p: ShieldParams, report: FeasibilityReport, allowed: float, robot: str, limits: str) -> str:
    """Why too many moving states fail: the fraction, the worst state and its pair."""
    w = report.worst_state
    assert w is not None  # infeasible_fraction > 0 ⇒ a worst state was kept
    return (
        f"shield parameters D={p.D:.4g} m², k_phi={p.k_phi:.4g}, eta={p.eta:.4g} are infeasible for "
        f"{robot} in {report.infeasible_fraction:.1%} of {report.n_moving} moving states "
        f"(allowed {allowed:.1%}) under {limits}; "
        f"worst: θ={np.round(w.q, 3)}, θ̇={np.round(w.dq, 3)}, "
        f"hand at {np.round(w.hand_position, 3).tolist()} moving {np.round(w.hand_velocity, 3).tolist()}, "
        f"pair {w.pair}, slack {w.slack:.4g} m² (must be ≤ 0)."
    )


# --------------------------------------------------------------------------------------------
# Argument checks


def _positive(name: str, value, allow_zero: bool = False) -> float:
    """``value`` as a finite float ``> 0`` (``≥ 0`` with ``allow_zero``), else :class:`ShieldConfigError`."""
    try:
        x = float(value)
    except (TypeError, ValueError):
        raise ShieldConfigError(f"{name} must be a number, got {value!r}") from None
    if isinstance(value, bool) or not math.isfinite(x) or x < 0 or (x == 0 and not allow_zero):
        kind = "non-negative" if allow_zero else "positive"
        raise ShieldConfigError(f"{name} must be a {kind} finite number, got {value!r}")
    return x


def _count(name: str, value) -> int:
    """``value`` as an integer ``≥ 1``, else :class:`ShieldConfigError`."""
    if isinstance(value, bool) or not isinstance(value, (int, np.integer)) or value < 1:
        raise ShieldConfigError(f"{name} must be an integer ≥ 1, got {value!r}")
    return int(value)


def _finite_params(params: ShieldParams | None, overrides: dict) -> None:
    """NaN/inf in a scalar parameter names the parameter (``resolved()`` would blame ``D`` for ``D_offset``)."""
    values = dict(overrides) if params is None else {k: getattr(params, k) for k in ShieldParams.__dataclass_fields__}
    for name in ("d_min", "D", "D_offset", "k_phi", "eta"):
        value = values.get(name)
        if value is None:
            continue
        try:
            finite = math.isfinite(float(value))
        except (TypeError, ValueError):
            finite = False
        if not finite:
            raise ShieldConfigError(f"{name} must be a finite number, got {value!r}")


# --------------------------------------------------------------------------------------------
# Rest states (the paper's condition)


def _rest_states(robot, p, a_max, v_max, control_dt, samples, rng, min_cap, part_radius):
    """Worst continuous and sampled slack over ``samples`` rest states (module doc); ``worst_q`` is judged's."""
    ubar = robot.limits.acceleration
    moving = [i for i, n in enumerate(robot.capsule_names) if n not in robot.static_capsules]
    tip = int(moving[-1])
    lo, hi = robot.limits.lower, robot.limits.upper
    D = float(p.D)
    d = np.sqrt(D + p.k_phi * v_max)
    worst_c, worst_s, worst_q, worst_judged = -np.inf, -np.inf, robot.neutral.copy(), -np.inf
    n_checked = n_excluded = 0
    zeros = np.zeros(robot.nq)
    for _ in range(samples):
        q = rng.uniform(lo, hi)
        kin = robot.kinematics(q, zeros)
        a, b = kin.capsules.a[tip], kin.capsules.b[tip]
        J = kin.point_jacobian(np.array([tip]), b[None])[0]  # (3, nv)
        basis, sv, _ = np.linalg.svd(J)
        basis = basis[:, : len(sv)][:, sv > 1e-9 * max(sv.max(), 1e-12)]  # reachable task directions
        n = basis @ rng.normal(size=basis.shape[1])
        n /= np.linalg.norm(n)
        if n @ (b - a) > 0:  # n = (c − p)/ρ points from the hand to the tip: hand beyond the tip
            n = -n
        if np.abs(n @ J) @ ubar < min_cap:
            n_excluded += 1
            continue
        index = _tip_index(kin, tip, n, b, d, v_max, part_radius, p)
        L, S = set_of_safe_control(index, p.k_phi, p.eta, a_max, switch=False)
        # Sampled loop: the next-sample row must be satisfiable inside Ω from the level set φ = 0.
        Ls, Ss = sampled_set_of_safe_control(index, p.k_phi, p.eta, a_max, control_dt, D, zeros, v_max)
        best = -np.abs(L[0]) @ ubar  # min over the box of L u
        cont = best - S[0]  # min φ̇ + η_R
        samp = -np.abs(Ls[0]) @ ubar - Ss[0]
        n_checked += 1
        judged = cont if p.discretization == "paper" else samp
        if judged > worst_judged:
            worst_q, worst_judged = q, judged
        worst_c, worst_s = max(worst_c, cont), max(worst_s, samp)
    return worst_c, worst_s, worst_q, n_checked, n_excluded


def _tip_index(kin, tip, n, b, d, v_max, part_radius, p):
    """Safety index of a hand at surface distance ``d`` beyond the tip, approaching at ``v_max``."""
    rho = d + kin.capsules.radius[tip] + part_radius
    human = HumanEstimate(
        names=("hand",),
        position=(b - rho * n)[None],
        velocity=(v_max * n)[None],
        radius=np.array([part_radius]),
        uncertainty=np.zeros(1),
    )
    return safety_index(kin, np.array([tip]), human, p.D, p.k_phi)


# --------------------------------------------------------------------------------------------
# Moving states


def sample_joint_state(
    rng: np.random.Generator, robot: RobotModel, speed_fraction: float = 1.0
) -> tuple[np.ndarray, np.ndarray]:
    """A configuration uniform in Γ and a viable velocity uniform within ``speed_fraction`` of the limits.

    Viable: braking at ``ū`` stops before the position limits (module doc), so the joint-limit
    interval of :mod:`shields.joint_limits` is non-empty.
    """
    lim = robot.limits
    q = rng.uniform(lim.lower, lim.upper)
    v = speed_fraction * lim.velocity
    up = np.minimum(v, np.sqrt(2.0 * lim.acceleration * np.maximum(lim.upper - q, 0.0)))
    down = np.maximum(-v, -np.sqrt(2.0 * lim.acceleration * np.maximum(q - lim.lower, 0.0)))
    return q, rng.uniform(down, up)


def _planar_z(robot: RobotModel) -> float | None:
    """The height of the plane a planar robot moves in (its links neither rise nor tilt), else ``None``."""
    kin = robot.kinematics(robot.neutral, np.zeros(robot.nq))
    if np.abs(kin.jacobians[2:5]).max() > 1e-9:  # linear z, angular x and y
        return None
    return float(np.mean(np.concatenate((kin.capsules.a[:, 2], kin.capsules.b[:, 2]))))


class _Region:
    """Where hand centres may be: the workspace box minus the keep-out cylinder (plain floats: called per draw)."""

    def __init__(self, bounds: HumanBounds, planar_z: float | None):
        self.low = [float(x) for x in bounds.workspace_low]
        self.high = [float(x) for x in bounds.workspace_high]
        self.radius, self.height = float(bounds.keep_out_radius), float(bounds.keep_out_height)
        self.planar_z = planar_z
        self._draw_low, self._draw_high = list(self.low), list(self.high)
        if planar_z is not None:  # hands in the robot's plane (which must lie in the workspace)
            self._draw_low[2] = self._draw_high[2] = planar_z

    def contains(self, x: np.ndarray) -> bool:
        """``x`` lies in the workspace box and outside the keep-out cylinder."""
        x0, x1, x2 = float(x[0]), float(x[1]), float(x[2])
        low, high = self.low, self.high
        if not (low[0] <= x0 <= high[0] and low[1] <= x1 <= high[1] and low[2] <= x2 <= high[2]):
            return False
        return x2 > self.height or math.hypot(x0, x1) >= self.radius

    def sample(self, rng: np.random.Generator) -> np.ndarray | None:
        """A point uniform in the region (``None`` after 100 rejected tries)."""
        for _ in range(100):
            x = rng.uniform(self._draw_low, self._draw_high)
            if self.contains(x):
                return x
        return None


def _hand(position: np.ndarray, velocity: np.ndarray, radius: float) -> HumanEstimate:
    """Hands (spheres of ``radius``) at ``position`` (…, 3) moving at ``velocity`` (…, 3), exactly perceived."""
    position = np.asarray(position, dtype=float).reshape(-1, 3)
    n = len(position)
    return HumanEstimate(tuple(f"hand{i}" for i in range(n)), position,
                         np.asarray(velocity, dtype=float).reshape(n, 3), np.full(n, radius), np.zeros(n))


def _draw_hand(rng: np.random.Generator, region: _Region, v_max: float) -> tuple:
    """The random part of one hand: a point of the region, an approach speed, a tangential velocity."""
    p0 = region.sample(rng)
    w = rng.uniform(0.0, v_max)  # approach speed nᵀṗ_r
    tangent = rng.normal(size=3)
    speed_t = rng.uniform(0.0, math.sqrt(max(v_max * v_max - w * w, 0.0)))
    return p0, w, tangent, speed_t


def _place_hand(draw: tuple, kin: Kinematics, guarded, segments, region: _Region, p: ShieldParams,
                part_radius: float):
    """The hand of ``draw`` on the ``φ = 0`` level set of its closest guarded pair, or ``None`` (rejected)."""
    p0, w, tangent, speed_t = draw
    if p0 is None:
        return None
    D = float(p.D)  # type: ignore[arg-type]  # resolved
    index = safety_index(kin, guarded, _hand(p0, np.zeros(3), part_radius), D, p.k_phi, segments)
    i = int(np.argmin(index.d))
    n = index.normal[i]
    closest = p0 + index.rho[i] * n
    tangent = tangent - (tangent @ n) * n
    if region.planar_z is not None:
        tangent[2] = 0.0
    norm = np.linalg.norm(tangent)
    velocity = w * n + (speed_t / norm * tangent if norm > 1e-12 else 0.0)
    d_dot = index.d_dot[i] - w  # the index was evaluated with the hand at rest: d_dot = nᵀċ
    level = D - p.k_phi * d_dot  # d|d| on φ = 0
    if level < p.d_min**2:  # below d_min: not reachable from the safe set
        return None
    rho = math.sqrt(level) + kin.capsules.radius[guarded[i]] + part_radius
    position = closest - rho * n  # on the normal through the closest point: same closest point
    if not region.contains(position):
        return None
    return position, velocity, int(guarded[i])


#: Most Newton steps that linearise a row at its own threshold (quadratic convergence: 2–5 suffice).
NEWTON_STEPS = 8


def _pair_rows(index: SafetyIndex, p: ShieldParams, a_max: float, v_max: float, dt: float,
               lo: np.ndarray, hi: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Sampled rows of every pair, each linearised at its own threshold (Newton steps from the clipped 0).

    A row depends on the linearisation only through ``β₀ = nᵀ(J_c u_lin + H_c)``; the next-sample
    φ₁ is concave and decreasing in β, so each tangent row demands ``nᵀJ_c u ≥ τ`` with ``τ`` at
    or above the exact threshold, and re-linearising at ``nᵀJ_c u_lin = τ`` is a Newton step
    towards it from the safe side. Rows that hold on the whole box ``[lo, hi]`` already cannot
    bind and are left as they are (re-linearising only loosens a row).
    """
    D = float(p.D)  # type: ignore[arg-type]  # resolved
    u0 = np.minimum(np.maximum(0.0, lo), hi)
    G, h = sampled_set_of_safe_control(index, p.k_phi, p.eta, a_max, dt, D, u0, v_max)
    G, h = G.copy(), h.copy()
    binding = np.maximum(G * lo, G * hi).sum(axis=1) > h
    for i in np.flatnonzero(binding):
        nJ = index.n_jacobian[i]
        nn = float(nJ @ nJ)
        if nn < 1e-18:  # the capsule cannot move along n: the row does not depend on u
            continue
        pair = SafetyIndex(*(f[i : i + 1] for f in index))
        previous = np.inf
        for _ in range(NEWTON_STEPS):
            slope = float(G[i] @ nJ) / nn  # G_i = slope nᵀJ_c, slope < 0
            tau = h[i] / slope  # the row: nᵀJ_c u ≥ τ
            if abs(tau - previous) <= 1e-12 * (1.0 + abs(tau)):
                break
            previous = tau
            Gi, h_i = sampled_set_of_safe_control(pair, p.k_phi, p.eta, a_max, dt, D, nJ * (tau / nn), v_max)
            G[i], h[i] = Gi[0], h_i[0]
    return G, h


def _box_min(G: np.ndarray, lo: np.ndarray, hi: np.ndarray) -> np.ndarray:
    """``min_{u ∈ [lo, hi]} G_i u`` for every row."""
    return np.minimum(G * lo, G * hi).sum(axis=1)


def min_max_slack(G: np.ndarray, h: np.ndarray, lo: np.ndarray, hi: np.ndarray) -> tuple[float, np.ndarray]:
    """``t* = min_{u ∈ [lo, hi]} max_i (G_i u − h_i)`` and a minimiser (an LP; DAQP, else SciPy's HiGHS).

    ``t* ≤ 0`` iff some ``u`` in the box satisfies every row.
    """
    G, h = np.asarray(G, dtype=float), np.asarray(h, dtype=float)
    lo, hi = np.asarray(lo, dtype=float), np.asarray(hi, dtype=float)
    m, nv = G.shape
    if m == 1:  # closed form: the box minimum of one linear function
        return float(_box_min(G, lo, hi)[0] - h[0]), np.where(G[0] > 0, lo, hi)
    import daqp

    # Variables (u, t): min t s.t. G u − t ≤ h, lo ≤ u ≤ hi; t is bounded by the box.
    bound = float(np.abs(G).sum(axis=1).max() * np.abs(np.concatenate((lo, hi))).max() + np.abs(h).max() + 1.0)
    A = np.hstack((G, -np.ones((m, 1))))
    f = np.zeros(nv + 1)
    f[-1] = 1.0
    upper = np.concatenate((hi, [bound], h))
    lower = np.concatenate((lo, [-bound], np.full(m, -1e30)))
    x, _, flag, _ = daqp.solve(np.zeros((nv + 1, nv + 1)), f, A, upper, lower, np.zeros(nv + 1 + m, dtype=np.int32),
                               eps_prox=1e-3)
    if flag == 1:
        u = np.minimum(np.maximum(x[:nv], lo), hi)
        return float(np.max(G @ u - h)), u
    from scipy.optimize import linprog  # pragma: no cover - DAQP has solved every LP measured

    res = linprog(f, A_ub=A, b_ub=h, bounds=list(zip(lo, hi)) + [(None, None)], method="highs")  # pragma: no cover
    if res.status != 0:  # pragma: no cover
        raise RuntimeError(f"feasibility LP failed: DAQP exit flag {flag}, HiGHS: {res.message}")
    u = np.minimum(np.maximum(res.x[:nv], lo), hi)  # pragma: no cover
    return float(np.max(G @ u - h)), u  # pragma: no cover


def sample_moving_states(
    robot: RobotModel,
    bounds: HumanBounds,
    control_dt: float,
    params: ShieldParams,
    samples: int,
    rng: np.random.Generator,
    *,
    speed_fraction: float = 1.0,
    hands: int = 1,
    part_radius: float = 0.05,
    keep_out_margin: float = 0.05,
    max_draws: int | None = None,
) -> tuple[list[MovingState], int]:
    """``samples`` moving states on the ``φ = 0`` level set with their rows (module doc).

    Args:
        robot: the robot model.
        bounds: human-motion bounds.
        control_dt: control period ``t_s`` [s].
        params: shield parameters.
        samples: states wanted.
        rng: random generator.
        speed_fraction: sampled ``|θ̇|`` up to this fraction of the velocity limits.
        hands: hands per state.
        part_radius: hand radius [m].
        keep_out_margin: clearance margin of the keep-out clipping [m].
        max_draws: give up after this many draws (``None``: ``50 samples``).

    Returns:
        The states and the number of rejected draws.
    """
    params = params.resolved()
    moving = np.array([i for i, n in enumerate(robot.capsule_names) if n not in robot.static_capsules], dtype=int)
    region = _Region(bounds, _planar_z(robot))
    clearance = params.d_min + part_radius + keep_out_margin
    states: list[MovingState] = []
    rejected = 0
    for draw in range(50 * samples if max_draws is None else max_draws):
        if len(states) == samples:
            break
        state = _moving_state(draw, rng, robot, bounds, control_dt, params, speed_fraction, hands, part_radius,
                              clearance, region, moving)
        if state is None:
            rejected += 1
        else:
            states.append(state)
    return states, rejected


def _moving_state(draw: int, rng: np.random.Generator, robot: RobotModel, bounds: HumanBounds, control_dt: float,
                  params: ShieldParams, speed_fraction: float, hands: int, part_radius: float, clearance: float,
                  region: _Region, moving: np.ndarray) -> MovingState | None:
    """One draw of :func:`sample_moving_states`: the state with its rows, or ``None`` if it is rejected."""
    a_max, v_max = bounds.max_acceleration, bounds.max_speed
    q, dq = sample_joint_state(rng, robot, speed_fraction)
    kin = robot.kinematics(q, dq)
    caps = kin.capsules
    a, b, reach = clip_to_reachable(caps.a[moving], caps.b[moving], caps.radius[moving], bounds.keep_out_radius,
                                    bounds.keep_out_height, clearance)
    guarded, segments = moving[reach], (a[reach], b[reach])
    # Every draw takes the same random numbers whatever happens to it, so draw k is the same
    # situation under any parameters (MovingState.draw pairs them across settings).
    draws = [_draw_hand(rng, region, v_max) for _k in range(hands)]
    tried = [_place_hand(x, kin, guarded, segments, region, params, part_radius) for x in draws] \
        if len(guarded) else [None]
    placed = [x for x in tried if x is not None]
    if len(placed) < hands:
        return None
    position = np.array([x[0] for x in placed])
    velocity = np.array([x[1] for x in placed])
    D = float(params.D)  # type: ignore[arg-type]  # resolved
    index = safety_index(kin, guarded, _hand(position, velocity, part_radius), D, params.k_phi, segments)
    if index.phi.max() > 1e-9 or index.d.min() < params.d_min:  # outside the safe set, or unreachable
        return None
    lo, hi = joint_limit_interval(q, dq, robot.limits, control_dt)
    G, h = _pair_rows(index, params, a_max, v_max, control_dt, lo, hi)
    slack, u = min_max_slack(G, h, lo, hi)
    level = tuple(int(np.flatnonzero(guarded == x[2])[0]) * hands + k for k, x in enumerate(placed))
    return MovingState(
        draw=draw, q=q, dq=dq, hand_position=position, hand_velocity=velocity, level_set_rows=level,
        capability=np.abs(index.n_jacobian[list(level)]) @ robot.limits.acceleration, rows=Constraint(G, h),
        row_capsules=tuple(robot.capsule_names[c] for c in index.capsule), row_parts=tuple(int(k) for k in index.part),
        phi=index.phi, distance=index.d, row_slack=_box_min(G, lo, hi) - h, lo=lo, hi=hi, slack=slack, u=u,
    )


def _moving_report(report: FeasibilityReport, robot: RobotModel, states: list[MovingState], rejected: int,
                   speed_fraction: float, min_cap: float) -> FeasibilityReport:
    """``report`` with the moving-state fields filled in from ``states``."""
    n = len(states)
    infeasible = np.array([s.infeasible for s in states], dtype=bool)
    capable = np.array([s.capability.min() >= min_cap for s in states], dtype=bool)
    pair_bad = np.array([(s.row_slack > SLACK_TOLERANCE).any() for s in states], dtype=bool)
    moving = [c for c in robot.capsule_names if c not in robot.static_capsules]
    per_capsule = dict.fromkeys(moving, 0)
    for s in states:
        for c in {s.row_capsules[i] for i in np.flatnonzero(s.row_slack > SLACK_TOLERANCE)}:
            per_capsule[c] += 1
    worst = max(states, key=lambda s: s.slack) if n else None
    return replace(
        report, moving=True, speed_fraction=float(speed_fraction), n_moving=n, n_rejected=rejected,
        infeasible_fraction=float(infeasible.mean()) if n else 0.0,
        n_capable=int(capable.sum()),
        capable_infeasible_fraction=float(infeasible[capable].mean()) if capable.any() else 0.0,
        pair_infeasible_fraction=float(pair_bad.mean()) if n else 0.0,
        capsule_infeasible_fraction={c: (k / n if n else 0.0) for c, k in per_capsule.items()},
        worst_slack=-math.inf if worst is None else worst.slack, worst_state=worst,
    )
