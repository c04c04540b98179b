"""The paper's feasibility condition (Section IV-B/D) as a user-callable check.

The safe set is invariant only if the robot can always make φ decrease on its boundary:
``min_{u ∈ Ω} φ̇ < 0`` whenever ``φ = 0``, for every human motion within the bounds. Section
IV-D states it "for φ = 0 and c being the robot end point", with the human kept away from the
base and the robot away from singular points. :func:`check_feasibility` samples exactly those
states:

* a configuration ``θ`` uniformly in Γ, the robot at rest (``θ̇ = 0``);
* a direction ``n = (c − p_r)/ρ`` in the end point's reachable task space with the hand beyond
  the tip (so the tip is the closest point), with the robot's acceleration capability in that direction
  ``Σ_i |nᵀJ_c e_i| ū_i ≥ min_capability`` (states below it are the near-singular ones the
  paper excludes; their fraction is reported);
* a hand on the ``φ = 0`` level set, approaching at the maximum speed: ``ḋ = −v_max``,
  ``d = √(D + k_φ v_max)``;

and evaluates both the continuous condition ``min_Ω φ̇ < −η_R`` (eq. 12–13, worst ``p̈``) and
the sampled one: the next-sample row of :func:`shields.safe_set.sampled_set_of_safe_control`
is satisfiable inside Ω on the level set ``φ = 0``. It raises :class:`ShieldConfigError` naming
the worst state otherwise.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from rsis_gym.robot import RobotModel
from rsis_gym.state import HumanBounds, HumanEstimate
from shields.config import ShieldParams, default_params
from shields.exceptions import ShieldConfigError
from shields.safe_set import sampled_set_of_safe_control, set_of_safe_control
from shields.safety_index import safety_index


@dataclass(frozen=True)
class FeasibilityReport:
    """Outcome of :func:`check_feasibility`.

    Attributes:
        worst_continuous: ``max over samples of (min_Ω φ̇ + η_R)`` [m²/s]; must be ``< 0``.
        worst_sampled: ``max over samples of (min_Ω L u − S)`` of the sampled row; must be ``≤ 0``.
        n_checked: samples evaluated.
        n_excluded: samples skipped as near-singular (capability below ``min_capability``).
        worst_q: configuration of the worst sample [rad].
    """

    worst_continuous: float
    worst_sampled: float
    n_checked: int
    n_excluded: int
    worst_q: np.ndarray

    @property
    def feasible(self) -> bool:
        """Both conditions hold on every checked sample."""
        return self.worst_continuous < 0.0 and self.worst_sampled <= 0.0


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
    **overrides,
) -> FeasibilityReport:
    """Check ``min_{u∈Ω} φ̇ < 0`` at ``φ = 0`` under the human bounds (Section IV-B).

    Args:
        robot: the robot model.
        bounds: human-motion bounds (``v_max``, ``a_max``).
        control_dt: control period ``t_s`` [s] for the sampled condition.
        params: shield parameters; ``None`` → the robot's defaults with ``overrides``.
        **overrides: :class:`ShieldParams` fields overriding the robot's defaults (``d_min``, …).
        samples: number of sampled states.
        seed: sampling seed.
        min_capability: exclude states whose tip acceleration capability along ``n`` is below
            this [m/s²]; ``None`` → ``2 a_max``.
        part_radius: radius of the sampled hand [m].
        raise_on_failure: raise instead of returning an infeasible report.

    Raises:
        ShieldConfigError: the parameters fail the condition on some sampled state.
    """
    p = (params if params is not None else default_params(robot.name, **overrides)).resolved()
    rng = np.random.default_rng(seed)
    ubar = robot.limits.acceleration
    a_max, v_max = bounds.max_acceleration, bounds.max_speed
    min_cap = 2.0 * a_max if min_capability is None else float(min_capability)
    moving = [i for i, n in enumerate(robot.capsule_names) if n not in robot.static_capsules]
    tip = int(moving[-1])
    lo, hi = robot.limits.lower, robot.limits.upper
    D = float(p.D if p.D is not None else 0.0)  # resolved() filled it in
    d = np.sqrt(D + p.k_phi * v_max)
    worst_c, worst_s, worst_q = -np.inf, -np.inf, robot.neutral.copy()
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
        if max(cont, samp) > max(worst_c, worst_s):
            worst_q = q
        worst_c, worst_s = max(worst_c, cont), max(worst_s, samp)
    report = FeasibilityReport(float(worst_c), float(worst_s), n_checked, n_excluded, worst_q)
    if n_checked == 0:
        raise ShieldConfigError(f"no sampled state of {robot.name} reaches min_capability={min_cap} m/s²")
    if raise_on_failure and not report.feasible:
        raise ShieldConfigError(
            f"shield parameters D={p.D:.4g} m², k_phi={p.k_phi:.4g}, eta={p.eta:.4g} are infeasible for "
            f"{robot.name} under v_max={v_max} m/s, a_max={a_max} m/s², t_s={control_dt} s: "
            f"at θ={np.round(worst_q, 3)} "
            f"min_Ω φ̇ + η = {worst_c:.4g} (must be < 0), sampled slack {worst_s:.4g} (must be ≤ 0). "
            "Increase k_phi or decrease D, eta or control_dt."
        )
    return report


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
