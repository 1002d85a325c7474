"""The MIT Cheetah leg: the env (`env`), its config, delays, motor, observation and reward, the
fused physics (`fused/`, the default) and MuJoCo MJX (`mjx_physics`, `mjx_solver`), with the
model (`leg.xml`) and the measured noise table (`leg_omega_noise.csv`) as package data.
Importing the package registers its names (the env's module is imported lazily on `make`)."""

from tdpo_jax.envs.registry import register

# Leg family (docs/leg.md#registered-variants). Fields are tdpo_jax.envs.leg.config.LegConfig's.
_LEG = "tdpo_jax.envs.leg.env:Leg"
# The "easy" builds (docs/leg.md#registered-variants): 400 Hz inner loop, no noise, simplified
# reward, no delays, and the fixed initial state of bench/trainer.py:250-262.
_LEG_EASY = dict(
    outer_rate=100,
    inner_rate=400,
    physics_timestep=2.5e-3,
    obs_noise=False,
    reward="simplified",
    torque_delay=0.0,
    observation_delay=0.0,
    theta_hip_init=(-0.8726, -0.8726),
    theta_knee_init=(-1.7453, -1.7453),
    pos_slider_init=(0.4, 0.4),
)
register("leg", _LEG)  # libRollout.so: 4 kHz, T 8000, γ 0.99975 (the TDPO run)
register("leg_100hz", _LEG, outer_rate=100)  # libRollout_100hz_xpo.so: 40 inner steps/action
register("leg_simplified", _LEG, reward="simplified")  # 4 kHz, simplified reward
register("leg_100hz_simplified", _LEG, outer_rate=100, reward="simplified")
register("leg_100hz_easy", _LEG, **_LEG_EASY)  # libRollout_100hz_xpo_easy.so
# libRollout_100hz_td3mlp_easy_nc.so: as easy, but 10 physics substeps and non-compliant contact
register(
    "leg_100hz_easy_nc",
    _LEG,
    **{**_LEG_EASY, "physics_timestep": 2.5e-4, "ground_contact": "noncompliant"},
)
