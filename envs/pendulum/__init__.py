"""The pendulum family: the stand-up pendulum and its E4-E6 variants (`env`), the swinging
pendulum with a frequency-domain reward (`nlr`), their shared dynamics (`dynamics`) and the
stand-up TDPO defaults (`defaults`). Importing the package registers its names (classes are
imported lazily on `make`)."""

from tdpo_jax.envs.registry import register

# Pendulum family (docs/pendulum.md#registered-names).
_PENDULUM = "tdpo_jax.envs.pendulum.env:Pendulum"
_NLR_PENDULUM = "tdpo_jax.envs.pendulum.nlr:NLRPendulum"
_PI = 3.141592653589793  # math.pi; spelled out so this block adds no import to the file

# gym Pendulum-v0 and its soft-horizon versions (E4, Table 3): the same 10 s at 20 / 100 / 500 Hz.
# `discount` is Table 3's γ, the payoff metric; each variant's TDPO training settings (γ = 1 − dt/τ,
# C₂, window, ...) follow from its config in envs/pendulum/defaults.py (issue 9).
register("pendulum", _PENDULUM)
register("pendulum_5x", _PENDULUM, dt=0.01, episode_length=1000, discount=0.998)
register("pendulum_25x", _PENDULUM, dt=0.002, episode_length=5000, discount=0.9996)
# The stand-up reward paid every k steps (E6, Fig. 20) and the torque applied d steps late (E5).
for _k in (2, 20, 200):
    register(f"pendulum_nonlocal_{_k}", _PENDULUM, reward_every=_k)
for _d in range(1, 6):
    register(f"pendulum_delay_{_d}", _PENDULUM, action_delay=_d)

# The swinging pendulum with a terminal frequency-domain reward (E1; code_cgym NLRPendulum-v1..8).
register("pendulum_nlr", _NLR_PENDULUM)  # the reference base class: T 0.5 s, offset π/2, std 0.1
for _name, (_period, _offset, _std) in {
    "v1": (0.5, _PI / 6, 0.2),
    "v2": (0.6, _PI / 6, 0.2),
    "v3": (0.5, _PI / 4, 0.2),
    "v4": (0.4, _PI / 6, 0.2),
    "v5": (0.5, _PI / 4, 0.5),
    "v6": (0.5, _PI / 3, 0.2),
    "v7": (0.5, 5 * _PI / 12, 0.2),
    "v8": (0.5, _PI / 2, _PI / 6),
}.items():
    register(
        f"pendulum_nlr_{_name}",
        _NLR_PENDULUM,
        T_des=_period,
        theta_offset=_offset,
        amplitude_std_target=_std,
    )
