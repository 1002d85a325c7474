"""TDPO defaults of the pendulum family, and why the stand-up pendulums use their own (issue 9).

The family's base: appendix C.9 with β = the action scale and α = the per-step reward gap
(C₂ = 100·α/β², δ_max = 1000·β, σ₀ = 0.1·β), a 50 ms perturbation window, 128 pairs, CG damping
λ = 0.01, training and scoring at the env's γ. The NLR pendulum keeps exactly that. The stand-up
family (`pendulum`, `_5x`, `_25x`, `_delay_d`, `_nonlocal_k`) overrides the training discount, C₂,
the line-search states and (long delays) the window, and keeps Table
3's γ as its payoff metric (`payoff_discount`). The measurements behind these choices (issue 9):
docs/pendulum.md#stand-up-defaults-and-why.
"""

from __future__ import annotations

from typing import Any

from tdpo_jax.envs.base import scaled_tdpo_defaults

# α: per-step reward gap between a null and a good policy. Measured on 500 random starts at
# dt 0.05, γ 0.99: u ≡ 0 scores −6.1 per step ((1−γ)/(1−γ^T)·Σγ^t r_t), an energy-pumping
# swing-up + PD balance controller −1.5; the gap 4.6 is rounded to 5. The per-step cost does not
# depend on dt, and the same measurement at dt 0.01 and 0.002 gives the same −6.1 / −1.5.
STAND_UP_REWARD_GAP = 5.0

# DeVine settings shared by the pendulum family. The reference leg perturbs 10 steps = 2.5 ms of a
# system whose fast dynamics last ~0.1 s; 50 ms is the same small fraction of the pendulum's
# 1.6 s swing period, kept in seconds so the soft-horizon variants perturb the same physical
# interval (1, 5, 25 steps). 128 pairs ≈ the reference's 126 distinct pairs.
# λ (CG damping, reference identity_stabilization = 2 on the leg) has no C.9 rule; it is chosen by
# CPU sweeps (python -m tdpo_jax.sweep, seeds 0-1): on `pendulum` after 300 iterations λ = 2 only
# reaches payoff −5.6 (from −5.7/−6.3), λ = 0.1 −4.0/−4.1, λ = 0.01 −4.1/−4.4 (600 iterations:
# −3.2/−4.3) (all at the old γ 0.99, C₂ 125); on pendulum_nlr_v1 λ = 2 never swings (see
# NLRPendulum's docstring).
PERTURBATION_WINDOW_S = 0.05
NUM_PAIRS = 128
CG_DAMPING = 0.01

# The stand-up family's overrides (docs/pendulum.md#stand-up-defaults-and-why): the training
# discount of a τ-second horizon, γ = 1 − dt/τ, with τ = 1 s (0.95 at 20 Hz, 0.99 at 100 Hz, 0.998
# at 500 Hz) or 0.5 s once the action delay reaches 0.15 s (then also the window L = d + 1), the
# payoff's own γ when rewards are paid less often than every τ; C₂ 10× below C.9's 125; 8
# line-search states.
TRAINING_TIME_CONSTANT_S = 1.0
DELAYED_TIME_CONSTANT_S = 0.5
LONG_DELAY_S = 0.15
STAND_UP_WASSERSTEIN_COEF = 12.5
STAND_UP_LINE_SEARCH_STATES = 8


def pendulum_tdpo_defaults(
    *,
    horizon: int,
    discount: float,
    dt: float,
    action_scale: float,
    reward_scale: float,
    cg_damping: float = CG_DAMPING,
) -> dict[str, Any]:
    """TDPO defaults of a pendulum env: C₂, δ_max, σ₀ by the C.9 rule plus the DeVine settings.

    Args:
      horizon: T, the episode length in steps.
      discount: γ, for training and for the payoff metric.
      dt: s, the control step (sets the window length in steps).
      action_scale: β, N·m.
      reward_scale: α, reward per step.
      cg_damping: λ, CG damping (C.9 gives no rule for it; see each env's docstring).
    Returns:
      A dict keyed by TDPOConfig / HParams field names.
    """
    return {
        "horizon": horizon,
        "discount": discount,
        "payoff_discount": discount,
        **scaled_tdpo_defaults(action_scale=action_scale, reward_scale=reward_scale),
        "num_pairs": NUM_PAIRS,
        "window": max(1, round(PERTURBATION_WINDOW_S / dt)),
        "cg_damping": cg_damping,
    }


def training_discount(dt: float, time_constant: float) -> float:
    """γ = 1 − dt/τ: the discount whose horizon 1/(1−γ) is τ seconds of control steps."""
    if not 0.0 < dt < time_constant:
        raise ValueError(f"need 0 < dt < time_constant, got dt={dt}, time_constant={time_constant}")
    return 1.0 - dt / time_constant


def stand_up_overrides(
    dt: float, action_delay: int, reward_every: int, payoff_discount: float
) -> dict[str, Any]:
    """The stand-up family's settings over `pendulum_tdpo_defaults` (docs/pendulum.md).

    Args:
      dt: s, the control step.
      action_delay: d, steps between a command and its torque.
      reward_every: k, steps between reward payments.
      payoff_discount: Table 3's γ of the variant (its payoff metric).
    Returns:
      discount (training γ), wasserstein_coef (C₂), line_search_states and, for long delays,
      window (L = d + 1).
    """
    # A small tolerance so that 3 steps of 0.05 s (0.15000000000000002 s) count as 0.15 s.
    delayed = action_delay * dt >= LONG_DELAY_S - 1e-9
    time_constant = DELAYED_TIME_CONSTANT_S if delayed else TRAINING_TIME_CONSTANT_S
    overrides: dict[str, Any] = {
        "discount": training_discount(dt, time_constant),
        "wasserstein_coef": STAND_UP_WASSERSTEIN_COEF,
        "line_search_states": STAND_UP_LINE_SEARCH_STATES,
    }
    if reward_every * dt > time_constant + 1e-9:
        # No shorter horizon sees a payment more than τ away: keep the metric's γ.
        overrides["discount"] = payoff_discount
    if delayed:
        overrides["window"] = max(action_delay + 1, round(PERTURBATION_WINDOW_S / dt))
    return overrides
