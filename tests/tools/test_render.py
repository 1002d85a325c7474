"""`python -m tdpo_jax.render`: the recorded drop, the drawing's kinematics, frames and files.

One leg episode (the final reference agent dropped from 0.7 m, 0.4 s, float32) is recorded once
for the module; its compile is most of this file's time.
"""

import json

import imageio.v3 as iio
import jax
import mujoco
import numpy as np
import pytest
from support import REFERENCE_AGENTS
from support.toy_envs import SmoothOscillator

from tdpo_jax import envs
from tdpo_jax.cli import render as render_cli
from tdpo_jax.policy import init_policy, load_policy, save_policy
from tdpo_jax.render import (
    DROP_THETA_HIP,
    DROP_THETA_KNEE,
    drop_overrides,
    episode_kind,
    record_episode,
)
from tdpo_jax.render.drawing import leg_points
from tdpo_jax.render.video import (
    drawn_frames,
    frame_indices,
    mujoco_frames,
    save_strip,
    write_video,
)

FINAL_AGENT = REFERENCE_AGENTS / "leg_4khz_step39997440000.npz"
STEPS = 1600  # 0.4 s at 4 kHz: the fall (contact at ~0.33 s) and the start of the catch


@pytest.fixture(scope="module")
def leg():
    env = envs.make("leg", **drop_overrides(0.7))
    params = load_policy(FINAL_AGENT, dtype=np.float32)
    return env, record_episode(env, params, jax.random.PRNGKey(0), STEPS)


def test_the_drop_starts_at_rest_at_0p7_m_and_lands(leg):
    _, episode = leg
    s = episode.signals
    np.testing.assert_allclose(episode.time[:3], [0, 1 / 4000, 2 / 4000])
    np.testing.assert_allclose(
        (s["hip_z"][0], s["theta_hip"][0], s["theta_knee"][0]),
        (0.7, DROP_THETA_HIP, DROP_THETA_KNEE),
        atol=1e-6,
    )
    landing = episode.time[np.argmax(s["ground_force"] > 0)]
    assert np.all(s["ground_force"][episode.time < 0.3] == 0)  # in the air
    assert 0.3 < landing < 0.36  # the foot starts 0.52 m up
    assert s["ground_force"].max() > 8.0  # more than the leg's weight (0.82 kg · g)


def test_drawn_kinematics_match_the_envs_own_sites(leg):
    _, episode = leg
    s = episode.signals
    _, knee, foot = leg_points(episode.geometry, s["hip_z"], s["theta_hip"], s["theta_knee"])
    np.testing.assert_allclose(knee[:, 1], s["knee_z"], atol=1e-5)
    np.testing.assert_allclose(foot[:, 0], s["foot_x"], atol=1e-5)
    np.testing.assert_allclose(foot[:, 1], s["foot_z"], atol=1e-5)


def test_frame_indices_subsample_to_the_video_rate():
    time = np.arange(8000) / 4000
    np.testing.assert_array_equal(frame_indices(time, fps=50), np.arange(0, 8000, 80))
    np.testing.assert_array_equal(frame_indices(time, 50, slowdown=4), np.arange(0, 8000, 20))
    with pytest.raises(ValueError, match="only 20 recorded states per second"):
        frame_indices(np.arange(200) * 0.05, fps=50)


def test_leg_video_and_strip_files(leg, tmp_path):
    _, episode = leg
    indices = frame_indices(episode.time, fps=50)
    frames = list(drawn_frames(episode, indices[[0, 0, -1]], width=160, height=128))
    assert frames[0].shape == (128, 160, 3) and frames[0].dtype == np.uint8
    np.testing.assert_array_equal(frames[0], frames[1])  # deterministic
    assert np.any(frames[0] != frames[2])  # the leg moved
    video = write_video(drawn_frames(episode, indices, 160, 128), tmp_path / "leg.mp4", fps=50)
    assert iio.imread(video).shape == (len(indices), 128, 160, 3)
    gif = write_video(drawn_frames(episode, indices[:5], 96, 96), tmp_path / "leg.gif", fps=25)
    assert iio.imread(gif).shape[0] == 5 and iio.immeta(gif)["duration"] == 40
    strip = save_strip(episode, (0.0, 0.2, 0.34), tmp_path / "strip.png")
    assert iio.imread(strip).shape[1] > 3 * 150  # three drawings side by side
    with pytest.raises(ValueError, match="divides 100"):
        write_video(iter(frames), tmp_path / "x.gif", fps=30)
    with pytest.raises(ValueError, match="suffix"):
        write_video(iter(frames), tmp_path / "x.avi", fps=50)


def test_mujoco_renderer_without_opengl_says_what_to_set(leg, monkeypatch):
    env, episode = leg

    def no_gl(*args, **kwargs):
        raise mujoco.FatalError("an OpenGL platform library has not been loaded")

    monkeypatch.setattr(mujoco, "Renderer", no_gl)
    with pytest.raises(RuntimeError, match="MUJOCO_GL=egl"):
        next(mujoco_frames(env.mj_model, episode, [0], 64, 64))


def test_mujoco_renderer_renders_or_says_why(leg):
    env, episode = leg
    try:
        frame = next(mujoco_frames(env.mj_model, episode, [0], 64, 48))
    except RuntimeError as error:  # this machine has no OpenGL backend
        assert "MUJOCO_GL" in str(error) and "--renderer matplotlib" in str(error)
    else:
        assert frame.shape == (48, 64, 3)


def test_only_legs_and_pendulums_are_drawn():
    assert episode_kind(envs.make("pendulum_nlr_v1")) == "pendulum"
    with pytest.raises(ValueError, match="cannot draw SmoothOscillator"):
        episode_kind(SmoothOscillator())


def test_cli_renders_a_pendulum_and_rejects_bad_input(tmp_path, capsys):
    policy = tmp_path / "policy.npz"
    save_policy(policy, init_policy(jax.random.PRNGKey(0), 3, 1))
    args = ["--env", "pendulum", "--policy", str(policy), "--duration", "2"]
    render_cli.main([*args, "--out", str(tmp_path / "p.gif"), "--strip", str(tmp_path / "p.png")])
    summary = json.loads(capsys.readouterr().out)
    assert (summary["kind"], summary["steps"], summary["fps"]) == ("pendulum", 40, 20)
    assert iio.imread(tmp_path / "p.gif").shape[0] == summary["frames"] == 40
    assert (tmp_path / "p.png").stat().st_size > 0
    for extra, message in (
        (["--drop-height", "0.5", "--out", "x.gif"], "--drop-height sets the leg's fixed drop"),
        ([], "nothing to write"),
        (["--out", "x.gif", "--fps", "50"], "only 20 recorded states per second"),
        (["--out", "x.avi"], "the suffix must be one of"),
        (["--strip", "x.abc"], "--strip 'x.abc': the suffix must be one of"),
        (["--out", "x.gif", "--renderer", "mujoco"], "needs an env with an MjModel"),
    ):
        with pytest.raises(SystemExit) as exit_:
            render_cli.main([*args, *extra])
        assert exit_.value.code == 2 and message in capsys.readouterr().err


def test_an_episode_that_diverges_is_not_drawn():
    from tdpo_jax.render import check_finite_episode
    from tdpo_jax.render.drawing import Episode

    theta = np.array([0.1, 0.2, 0.4, np.nan, np.nan])
    episode = Episode("pendulum", np.arange(5) * 0.05, {"theta": theta, "torque": np.zeros(5)}, 1)
    with pytest.raises(ValueError, match=r"diverged: theta is not finite from step 3 \(t = 0.15"):
        check_finite_episode(episode)
    check_finite_episode(episode._replace(signals={"theta": np.zeros(5)}))


def test_cli_renders_a_baselines_policy_with_its_squash_and_scale(tmp_path, capsys):
    from tdpo_jax.baselines.saved_policy import (
        PolicyTransformEnv,
        identity_transform,
        save_transformed_policy,
    )

    env = envs.make("pendulum")
    params = init_policy(jax.random.PRNGKey(0), 3, 1)
    out = sorted(params)[-1]
    params[out]["weight"] = params[out]["weight"] * 3000.0  # raw outputs far beyond ±1
    transform = identity_transform(3, 1, 2.0)._replace(squash="tanh")
    policy = tmp_path / "ppo_seed0.npz"
    save_transformed_policy(policy, params, transform)
    episode = record_episode(PolicyTransformEnv(env, transform), params, jax.random.PRNGKey(0), 40)
    torque = episode.signals["torque"]
    assert np.max(np.abs(torque)) <= 2.0 and np.max(np.abs(torque)) > 1.5  # 2·tanh(raw)
    args = ["--env", "pendulum", "--policy", str(policy), "--duration", "2"]
    render_cli.main([*args, "--strip", str(tmp_path / "p.png")])
    assert json.loads(capsys.readouterr().out)["kind"] == "pendulum"
    with pytest.raises(SystemExit) as exit_:
        render_cli.main([*args, "--strip", str(tmp_path / "q.png"), "--policy-kind", "mlp"])
    assert exit_.value.code == 2 and "pass --policy-kind transformed" in capsys.readouterr().err
