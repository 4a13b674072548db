"""The gymnasium environment over MAVLink: checker, seeding, actions, events, other libraries."""

from __future__ import annotations

import math
import warnings

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env

import agents  # noqa: F401  (registers the environments)
from agents.env.sar_env import SarEnv


@pytest.fixture(scope="module")
def env():
    e = SarEnv("e2")
    yield e
    e.close()


def test_env_checker_passes_without_warnings(env: SarEnv) -> None:
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        check_env(env, skip_render_check=True)
    ours = [str(w.message) for w in caught if "gymnasium" in str(w.filename)]
    assert not ours, ours


def test_registered_ids_make_the_env() -> None:
    e = gym.make("UavSar-v0", mission="e3")
    obs, _ = e.reset(seed=0)
    assert obs.shape == e.observation_space.shape == (90,)
    assert e.unwrapped.info.name == "e3"
    e.close()


def _rollout(env: SarEnv, seed: int, actions: np.ndarray):
    obs, _ = env.reset(seed=seed)
    out = [obs]
    for a in actions:
        obs, r, term, trunc, info = env.step(a)
        out.append(np.append(obs, r))
        if term or trunc:
            break
    return np.concatenate(out)


def test_same_seed_same_episode(env: SarEnv) -> None:
    acts = np.random.default_rng(0).uniform(-1, 1, (60, 2))
    a = _rollout(env, 5, acts)
    b = _rollout(env, 5, acts)
    c = _rollout(env, 6, acts)
    np.testing.assert_array_equal(a, b)
    assert a.shape != c.shape or not np.array_equal(a, c)


def test_speed_ratio_and_steering(env: SarEnv) -> None:
    env.reset(seed=2)
    for _ in range(15):
        _, _, term, _, _ = env.step(np.array([0.0, 0.0]))
    tel = env.client.telemetry
    assert tel.horizontal_speed < 0.3 and not term  # u1 = 0 is "stop"
    for _ in range(40):
        env.step(np.array([-0.5, 0.0]))
    tel = env.client.telemetry
    c, s = math.cos(tel.yaw), math.sin(tel.yaw)
    along = c * tel.velocity_ned[0] + s * tel.velocity_ned[1]
    assert along == pytest.approx(-11.0, abs=1.0)  # u1 = -0.5 backs up at half speed
    env.reset(seed=2)
    yaw0 = env.client.telemetry.yaw
    _, _, _, _, info = env.step(np.array([0.5, 1.0]))  # half speed, full right turn
    env.step(np.array([0.5, 0.0]))
    turned = math.atan2(
        math.sin(env.client.telemetry.yaw - yaw0), math.cos(env.client.telemetry.yaw - yaw0)
    )
    assert turned > math.radians(5)  # clockwise seen from above (NED yaw grows)
    assert abs(env.client.telemetry.position_ned[2] + 10.0) < 0.5


def test_info_carries_events_and_reward_terms(env: SarEnv) -> None:
    env.reset(seed=4)
    total = 0.0
    for _ in range(300):
        # fly straight at full speed: this ends in a collision or leaving the area
        _, r, term, trunc, info = env.step(np.array([1.0, 0.0]))
        total += r
        terms = info["terms"]
        assert terms["reward"] == pytest.approx(r)
        assert {"r_time", "r_energy", "r_obstacle", "r_human", "r_shaping"} <= set(terms)
        assert -1.0 <= terms["r_energy"] <= 0 and terms["r_time"] == -1.0
        if term or trunc:
            break
    assert term
    assert info["collision"] or info["out_of_area"] or info["human_failure"] or info["is_success"]
    cfg = env.reward_fn.cfg
    if not info["is_success"]:
        failures = (cfg.collision_penalty, cfg.out_of_area_penalty, cfg.human_failure_penalty)
        assert -info["terms"]["r_terminal"] in failures
    assert info["path_length_m"] > 10.0 and info["energy_j"] > 100.0
    flags = ("is_success", "collision", "human_failure", "out_of_area", "battery_empty")
    assert sum(bool(info[k]) for k in flags) == 1  # one outcome, whatever else happened


def _progress_sum(env: SarEnv, seed: int, actions: np.ndarray) -> tuple[float, float, dict, int]:
    """Sum of the progress term over an episode, Phi(s_0), the last info, T."""
    _, info0 = env.reset(seed=seed)
    phi0 = env.reward_fn.potential(info0["survivor_distance_m"])
    total, t = 0.0, 0
    for a in actions:
        _, _, term, trunc, info = env.step(a)
        total += info["terms"]["r_shaping"]
        t += 1
        if term or trunc:
            break
    return total, phi0, info, t


def test_progress_telescopes_over_real_episodes(env: SarEnv) -> None:
    """sum_t F_t = Phi(s_T) - Phi(s_0), episodes ended or cut short alike."""
    for seed, actions in (
        (4, np.tile([1.0, 0.0], (300, 1))),  # full speed straight ahead: it ends
        (7, np.random.default_rng(1).uniform(-0.3, 0.3, (40, 2))),  # a random walk, cut
    ):
        total, phi0, info, steps = _progress_sum(env, seed, actions)
        phi_t = env.reward_fn.potential(info["survivor_distance_m"])
        assert phi0 < -20.0 * env.reward_fn.progress_per_m  # starts beyond 20 m
        assert total == pytest.approx(phi_t - phi0, abs=1e-6)
    assert steps == 40 and info["outcome"] is None


def test_actions_beyond_the_box_fly_as_its_edge(env: SarEnv) -> None:
    acts = np.random.default_rng(1).uniform(-1, 1, (30, 2))
    acts[::3] = np.sign(acts[::3])
    acts[::4, 1] = -0.0
    wide = acts * np.where(np.abs(acts) == 1.0, 7.0, 1.0)
    assert np.abs(wide).max() == 7.0
    edge = _rollout(env, 8, acts)
    assert edge.tobytes() == _rollout(env, 8, wide).tobytes()


def test_bad_actions_are_refused(env: SarEnv) -> None:
    env.reset(seed=1)
    for bad in ([np.nan, 0.0], [0.0, np.inf], [0.0], [[1.0, 2.0, 3.0]]):
        with pytest.raises(ValueError, match="action"):
            env.step(np.array(bad, dtype=float))
    with pytest.raises(ValueError, match="render_mode"):
        SarEnv("e2", render_mode="human")


def test_stable_baselines3_td3_trains_on_it_unchanged() -> None:
    from stable_baselines3 import TD3

    e = gym.make("UavSar-train-v0")
    model = TD3(
        "MlpPolicy",
        e,
        learning_starts=50,
        batch_size=32,
        seed=0,
        policy_kwargs={"net_arch": [64, 64]},
        verbose=0,
    )
    model.learn(total_timesteps=200)
    obs, _ = e.reset(seed=0)
    action, _ = model.predict(obs, deterministic=True)
    assert e.action_space.contains(action)
    e.close()
