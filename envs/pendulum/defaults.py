"""TDPO defaults of the pendulum family, and why the stand-up pendulums use their own (issue 9).

The family's base: appendix C.9 with β = the action scale and α = the per-step reward gap
(C₂ = 100·α/β², δ_max = 1000·β, σ₀ = 0.1·β), a 50 ms perturbation window, 128 pairs, CG damping
λ = 0.01, training and scoring at the env's γ. The NLR pendulum keeps exactly that. The stand-up
family (`pendulum`, `_5x`, `_25x`, `_delay_d`, `_nonlocal_k`) overrides the training discount, C₂,
the line-search states and (long delays) the window, by the measurements below, and keeps Table
3's γ as its payoff metric (`payoff_discount`). The reference behaviour on `pendulum` is
`--discount 0.99 --wasserstein-coef 125 --line-search-states 24` (`_5x`: `--discount 0.998`,
`_25x`: `0.9996`; delays: also `--window 1`). Every number: 2-core CPU of the dev machine, float32,
payoff = `tdpo_jax.evaluate`'s normalised discounted payoff at the env's γ (Table 3's 0.99 for
`pendulum`) on 64 fixed initial states; runs in experiments/results/pendulum_tdpo_cpu.json
(`python experiments/pendulum_tdpo.py`, `pendulum_diagnostics.py`).

Why the old defaults (train at γ 0.99, C₂ = 125, 24 line-search states) stall near −3.6:
  * Not the trust region and not CG: δ_max = 2000 never binds (α_max = 1/C₂ in every iteration of
    every run); at γ 0.99 CG ends at a median relative residual of 6-7 % (γ 0.95: 8-21 %).
  * The line search rejects the steps: at γ 0.99 it keeps a median 7e-3 of the step over 300
    iterations and 1.4e-3 over 600 (c = 1 in 4-6 % of iterations; σ shrinks 0.2 → 0.05), at
    γ 0.95 the whole step (c = 1 in 82-84 %; σ → 0.13). A smaller C₂ does not help γ 0.99
    (C₂ 4 / 12.5: −3.50 / −3.39 after 160 iterations), so the step's direction is the problem.
  * The direction is noise. At the policy where the old defaults plateau (300 iterations, payoff
    −3.6, 0 of 256 episodes ending upright), the per-pair DeVine gradients at γ 0.99 have
    SNR ‖ḡ‖²/(tr Cov/N) = 0.014 at N = 128, independent 128-pair batches point in unrelated
    directions (mean cosine −0.02), their mean has cosine −0.15 with the autodiff gradient of
    the same γ-payoff, and 1 % of the pairs carry 82 % of Σ‖g_i‖². The reason is that Q is not
    locally linear in the action over a ~100-step horizon: the antithetic even/odd ratio
    (Â(ε)+Â(−ε)) / (Â(ε)−Â(−ε)) (RMS) is 1.26 at σ₀ = 0.2 and still 0.74 at σ₀/16, where a smooth
    Q would give ∝ σ: a small torque change moves the moment (or swing) at which the pendulum
    comes over the top, a jump in the return. At the initial policy every γ is fine (cosine with
    autodiff ≥ 0.98), which is why γ 0.99 is the fastest for the first ~40 iterations (−4.5).
  * A shorter horizon discounts those jumps: with γ 0.9 the same plateau policy's gradient has
    SNR 2.4, batch cosine 0.67 and cosine 0.97 with autodiff. Final payoff by training γ (300
    iterations, C₂ 125, 3 seeds): 0.9 −1.97, 0.93 −1.31, 0.95 −1.257, 0.97 −2.86, 0.98 −3.65,
    0.99 −3.96. γ 0.95 (a 1 s horizon at 20 Hz) is the best on the γ-0.99 metric: shorter ones
    optimise a myopic objective (0.93: −1.27 at best), longer ones stall.
  * C₂: with γ 0.95 the line search still takes the largest step 80 % of the time at C₂ 125, so
    C.9's transfer of the leg's constant is ~10× too cautious here: after 200 iterations C₂ 125
    −2.26, 40 −1.245, 12.5 −1.244, 4 −1.256, 1.25 −1.246 (2 seeds); 12.5 is the middle of the
    plateau. σ₀ 0.05-0.5 all give −1.247 to −1.251; λ 0.1 is worse than 0.01 (−1.27 vs −1.25).
  * Line-search states: 8 instead of 24 cuts an iteration from 94400 to 65600 env steps and
    reaches −1.24 at 5.2·10⁶ steps instead of 9.4·10⁶; no line search at all (C.3) also works
    (C₂ 12.5: −1.249 at 8.2·10⁶) but keeps no guard against a bad step.

Result on `pendulum` (8 seeds, 1.5·10⁷ env steps = 230 iterations): −1.246 ± 0.005 (worst seed
−1.257) against the old defaults' −3.87 ± 0.19 (8 seeds, 1.5·10⁷) and Brax PPO's −1.269 ± 0.005
(issue 9, γ 0.95, 1.5·10⁷ steps): at equal env steps TDPO is at least as good; 7 of 8 seeds pass
PPO's final payoff by 5.2·10⁶ steps (80 iterations).

Action delay (E5) is not a defect of the estimator: the env matches §7.1/E5 (tests: an impulse
arrives exactly d steps late; the DeVine δ is the command offset and the torque changes at
t_b + d), and Q from t_b includes the delayed effect. It is the same horizon effect, stronger:
at γ 0.95 delays of 1-2 steps learn (−1.30, −1.32; 230 iterations, 2 seeds) but 3-5 steps stall
(−3.23, −3.33, −3.37); at the d = 3 plateau the γ-0.95 estimator shows the jumps again
(non-linearity 1.08 at σ₀, 0.76 at σ₀/16; cosine with autodiff −0.76) while a γ-0.9 one on the
same policy is smooth and consistent (0.55 → 0.13; SNR 5.6; cosine 0.997). At γ 0.9 the delays
learn (−1.50, −1.84, −2.24; γ 0.93 at d = 3: −1.45; Brax PPO at d = 3: −1.93 ± 0.22); γ 0.9
costs d = 1-2 a little (−1.39, −1.38) and γ 0.85 is worse everywhere. A window L = d + 1 adds to
it at γ 0.9: d = 3 −1.48 (L 4) vs −1.50, d = 4 −1.57 vs −1.84 ± 0.25, d = 5 −2.03 ± 0.06 vs
−2.41 ± 0.41 (4 seeds); at γ 0.95 it rescues one of two d = 3 seeds only. Hence delays ≥ 0.15 s
train with a 0.5 s horizon and L = d + 1.

Non-local rewards (E6): paid every 2 or 20 steps the reward still falls inside the 1 s horizon
(−1.255, −1.251 ≈ plain / γ, the payment's compounding). Paid once at the end (`_nonlocal_200`)
no discount shortens the credit assignment, since every Q-difference is the change of that one
payment: γ 0.95 learns nothing (−5.59), γ 0.99 −3.12 ± 0.29, 0.995 −3.87, 0.999 −3.50 (2 seeds,
230 iterations), so a payment interval beyond τ keeps the metric's γ (0.99); not solved.

Soft horizon (E4): the rule γ = 1 − dt/1 s carries over to `_5x` (γ 0.99: −1.249; 0.995 −1.241;
Table 3's 0.998 stalls at −3.66; 7.5·10⁷ env steps = 230 iterations, 2 seeds, γ-0.998 metric)
and to `_25x` (γ 0.998: −1.249 ± 0.000 after 2.5·10⁸ env steps = 150 iterations, 2 seeds,
γ-0.9996 metric; −1.26 after 50 and 110 iterations).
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

# The stand-up family's overrides (module docstring): the training discount of a τ-second horizon,
# γ = 1 − dt/τ, with τ = 1 s (0.95 at 20 Hz, 0.99 at 100 Hz, 0.998 at 500 Hz) or 0.5 s once the
# action delay reaches 0.15 s (then also the window L = d + 1), the payoff's own γ when rewards are
# paid less often than every τ; C₂ 10× below C.9's 125; 8 line-search states.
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
    """The stand-up family's settings over `pendulum_tdpo_defaults` (module docstring).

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
