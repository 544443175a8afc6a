"""Agents (pipelines/agents): bootstrap rule, Double DQN, dueling head, replay memory, epsilon
schedules, learning on CartPole and on a chain, checkpoints and resume. Fast (< 60 s)."""

from __future__ import annotations

import math
from dataclasses import replace

import gymnasium as gym
import numpy as np
import pytest
import torch
from gymnasium import spaces
from torch import nn

from pipelines.agents.networks import network_input
from pipelines.config import DQNConfig, EpsilonSchedule, QLearningConfig
from pipelines.agents import (
    Batch,
    DQNAgent,
    QHead,
    ReplayMemory,
    StopTraining,
    SurveyDiscretiser,
    count_parameters,
    evaluate_agent,
    make_q_network,
    obs_to_tensor,
    paper_flatten_size,
    run_random,
    td_target,
    train_dqn,
    train_q_learning,
)

# --------------------------------------------------------------------------------------------
# Small envs
# --------------------------------------------------------------------------------------------


class ChainEnv(gym.Env):
    """States 0..n-1 in a row, start at 0; action 1 moves right, 0 left (walls hold). Reaching
    n-1 terminates with reward +1; every other step costs 0.01; truncated after ``limit`` steps.
    Optimal policy: always right; optimal return 1 - 0.01 (n - 2)."""

    def __init__(self, n: int = 6, limit: int = 30):
        self.n, self.limit = n, limit
        self.observation_space = spaces.Discrete(n)
        self.action_space = spaces.Discrete(2)

    def reset(self, *, seed=None, options=None):
        super().reset(seed=seed)
        self.s, self.t = 0, 0
        return self.s, {}

    def step(self, action):
        self.t += 1
        self.s = min(self.s + 1, self.n - 1) if action == 1 else max(self.s - 1, 0)
        terminated = self.s == self.n - 1
        reward = 1.0 if terminated else -0.01
        return self.s, reward, terminated, self.t >= self.limit and not terminated, {}


class CounterEnv(gym.Env):
    """Box obs = [t] (the step count); never terminates, truncated after ``limit`` steps."""

    def __init__(self, limit: int = 5):
        self.limit = limit
        self.observation_space = spaces.Box(-np.inf, np.inf, (1,), np.float32)
        self.action_space = spaces.Discrete(2)

    def reset(self, *, seed=None, options=None):
        super().reset(seed=seed)
        self.t = 0
        return np.array([0.0], np.float32), {}

    def step(self, action):
        self.t += 1
        return np.array([float(self.t)], np.float32), 0.0, False, self.t >= self.limit, {"t": self.t}


class FakeSurveyEnv(gym.Env):
    """The survey env's observation and action shapes with trivial dynamics: reward 1 for
    action 0, episodes of 8 steps."""

    def __init__(self):
        self.observation_space = spaces.Dict({
            "bscan": spaces.Box(0.0, 1.0, (1, 64, 64), np.float32),
            "platform": spaces.Box(-np.inf, np.inf, (7,), np.float32),
        })
        self.action_space = spaces.Discrete(48)

    def _obs(self):
        return {"bscan": self.np_random.random((1, 64, 64), dtype=np.float32),
                "platform": np.array([self.t / 8, 0.5, 1 - self.t / 8, 1, 0, 0, 0.1], np.float32)}

    def reset(self, *, seed=None, options=None):
        super().reset(seed=seed)
        self.t = 0
        return self._obs(), {"r_i": 0.0}

    def step(self, action):
        self.t += 1
        return self._obs(), float(action == 0), False, self.t >= 8, {"r_i": 0.7}


class FixedQ(nn.Module):
    """A 'network' whose Q-values are the observation vector itself times ``scale``."""

    kind = "mlp"  # inputs are laid out as one vector

    def __init__(self, scale: float = 1.0):
        super().__init__()
        self.scale = scale

    def forward(self, x):
        return x["vector"] * self.scale


def _box_agent(**kw) -> DQNAgent:
    space = spaces.Box(-np.inf, np.inf, (2,), np.float32)
    return DQNAgent(space, spaces.Discrete(2), DQNConfig(network="mlp", mlp_hidden=(8,), **kw))


# --------------------------------------------------------------------------------------------
# Targets
# --------------------------------------------------------------------------------------------


def test_bootstrap_terminated_gives_reward_truncated_bootstraps():
    agent = _box_agent(gamma=0.9, double_dqn=False)
    agent.target = FixedQ()  # Q^(s', .) = s'
    batch = Batch(
        obs=np.zeros((3, 2), np.float32),
        actions=np.array([0, 1, 0]),
        rewards=np.array([0.5, 1.0, -2.0], np.float32),
        next_obs=np.array([[1.0, 3.0], [2.0, 5.0], [7.0, -1.0]], np.float32),
        terminated=np.array([1.0, 0.0, 0.0], np.float32),  # 2nd and 3rd: not terminal (e.g. truncated)
    )
    y = agent.compute_targets(batch).numpy()
    assert y[0] == pytest.approx(0.5, abs=0)          # terminated: exactly r
    assert y[1] == pytest.approx(1.0 + 0.9 * 5.0)     # bootstraps on max_a' Q^ = 5
    assert y[2] == pytest.approx(-2.0 + 0.9 * 7.0)


def test_truncated_transition_stores_real_final_obs_and_not_terminal():
    env = CounterEnv(limit=5)
    cfg = DQNConfig(network="mlp", mlp_hidden=(8,), learning_starts=10_000, buffer_size=100)
    res = train_dqn(env, cfg, episodes=2)
    m = res.memory
    assert len(m) == 10
    # transition 4 is the last of episode 1: s = [4], s' = the final obs [5] (not the reset [0])
    assert m.obs[""][4, 0] == 4.0 and m.next_obs[""][4, 0] == 5.0
    assert m.terminated[4] == 0.0 and m.terminated[:10].sum() == 0
    assert m.obs[""][5, 0] == 0.0  # the next episode starts from the reset observation
    assert [h["truncated"] for h in res.history] == [True, True]


def test_double_dqn_uses_online_argmax_and_target_value():
    agent = _box_agent(gamma=1.0, double_dqn=True)
    agent.q = FixedQ(1.0)      # online: Q(s', .) = s'  -> argmax = 1 for s' = [1, 2]
    agent.target = FixedQ(-1.0)  # target: Q^(s', .) = -s' -> value of action 1 = -2
    batch = Batch(np.zeros((1, 2), np.float32), np.array([0]), np.array([0.0], np.float32),
                  np.array([[1.0, 2.0]], np.float32), np.array([0.0], np.float32))
    assert agent.compute_targets(batch).item() == pytest.approx(-2.0)
    # vanilla DQN would take max_a' Q^ = -1
    assert td_target(torch.zeros(1), torch.zeros(1), torch.tensor([[-1.0, -2.0]]), 1.0).item() == pytest.approx(-1.0)
    # and terminated zeroes the bootstrap in the double form too
    y = td_target(torch.tensor([3.0]), torch.ones(1), torch.tensor([[-1.0, -2.0]]), 1.0, torch.tensor([[1.0, 2.0]]))
    assert y.item() == 3.0


def test_dueling_head_is_value_plus_centred_advantage():
    torch.manual_seed(0)
    head = QHead(5, 4, hidden=(6,), dueling=True)
    f = torch.randn(3, 5)
    v, a = head.value(f), head.advantage(f)
    assert torch.allclose(head(f), v + a - a.mean(dim=1, keepdim=True))
    # mean over actions of Q equals V
    assert torch.allclose(head(f).mean(dim=1, keepdim=True), v, atol=1e-6)


def test_update_reduces_loss():
    agent = _box_agent(learning_rate=1e-2)
    rng = np.random.default_rng(0)
    b = Batch(rng.normal(size=(32, 2)).astype(np.float32), rng.integers(0, 2, 32), np.ones(32, np.float32),
              rng.normal(size=(32, 2)).astype(np.float32), np.ones(32, np.float32))
    first = agent.update(b)
    for _ in range(50):
        last = agent.update(b)
    assert last < first and agent.updates == 51


# --------------------------------------------------------------------------------------------
# Networks
# --------------------------------------------------------------------------------------------


def test_networks_shapes_and_sizes():
    env = FakeSurveyEnv()
    sp = env.observation_space
    obs = sp.sample()
    assert paper_flatten_size(64, 64) == 14 * 14 * 256 == 50_176
    sizes = {}
    for kind in ("light", "paper", "mlp"):
        for dueling in (False, True):
            net = make_q_network(sp, 48, kind, dueling)
            q = net(network_input(net, sp, obs, "cpu", batched=False))
            assert q.shape == (1, 48)
            sizes[kind, dueling] = count_parameters(net)
    x = obs_to_tensor(sp, obs, batched=False)
    assert x["image"].shape == (1, 1, 64, 64) and x["vector"].shape == (1, 7)
    assert 150_000 < sizes["light", False] < 300_000
    # Table II: conv 2,560 + conv 590,080 + Dense((50,176 + 7) -> 48)
    assert sizes["paper", False] == 2_560 + 590_080 + (50_176 + 7) * 48 + 48
    small = make_q_network(sp, 48, "light", conv_channels=(16, 32, 32))
    assert small(network_input(small, sp, obs, "cpu", batched=False)).shape == (1, 48)
    # convolutions 16*25+16 + 32*16*9+32 + 32*32*9+32, Linear(512, 128), vector Linear(7, 64), head
    assert count_parameters(small) == (416 + 4_640 + 9_248 + 512 * 128 + 128 + 7 * 64 + 64
                                       + 192 * 128 + 128 + 128 * 48 + 48)
    with pytest.raises(ValueError, match="three positive"):
        make_q_network(sp, 48, "light", conv_channels=(16, 32))
    img = spaces.Box(0.0, 1.0, (1, 64, 64), np.float32)
    assert make_q_network(img, 48, "paper").encoder.out_features == 50_176
    with pytest.raises(ValueError, match="needs an image"):
        make_q_network(spaces.Box(-1, 1, (4,), np.float32), 2, "light")


# --------------------------------------------------------------------------------------------
# Replay memory
# --------------------------------------------------------------------------------------------


@pytest.mark.parametrize("storage", ["float16", "uint8", "float32"])
def test_replay_shapes_box_and_dict(storage):
    vec = spaces.Box(-np.inf, np.inf, (4,), np.float32)
    img = spaces.Box(0.0, 1.0, (1, 64, 64), np.float32)
    dct = FakeSurveyEnv().observation_space
    for sp in (vec, img, dct):
        sp.seed(0)
        m = ReplayMemory(sp, capacity=10, seed=1, image_storage=storage)
        first = None
        for i in range(13):
            o, n = sp.sample(), sp.sample()
            first = first if first is not None else o
            m.add(o, i % 3, float(i), n, i % 2 == 0)
        assert len(m) == 10 and m.pos == 3  # ring buffer wrapped
        b = m.sample(32)
        assert b.actions.shape == (32,) and b.actions.dtype == np.int64
        assert b.rewards.shape == (32,) and b.terminated.shape == (32,)
        assert set(np.unique(b.rewards)) <= set(map(float, range(3, 13)))  # the oldest 3 were overwritten
        if isinstance(sp, spaces.Dict):
            assert b.obs["bscan"].shape == (32, 1, 64, 64) and b.obs["platform"].shape == (32, 7)
            assert b.obs["bscan"].dtype == np.float32 and b.next_obs["platform"].dtype == np.float32
        else:
            assert b.obs.shape == (32, *sp.shape) and b.next_obs.dtype == np.float32
    # images round-trip within the storage's precision
    m = ReplayMemory(img, 4, image_storage=storage)
    x = img.sample()
    m.add(x, 0, 0.0, x, False)
    tol = {"float32": 0.0, "float16": 5e-4, "uint8": 1 / 510 + 1e-6}[storage]
    assert np.max(np.abs(m.sample(1).obs[0] - x)) <= tol


def test_replay_sampling_is_seeded():
    sp = spaces.Box(-1, 1, (3,), np.float32)
    mems = [ReplayMemory(sp, 50, seed=7) for _ in range(2)]
    for i in range(50):
        for m in mems:
            m.add(np.full(3, i, np.float32), 0, i, np.zeros(3, np.float32), False)
    assert np.array_equal(mems[0].sample(16).rewards, mems[1].sample(16).rewards)


# --------------------------------------------------------------------------------------------
# Epsilon schedules
# --------------------------------------------------------------------------------------------


def test_epsilon_schedules():
    d = EpsilonSchedule(kind="decay", decay=0.99975, end=0.001, unit="step")
    assert d.value(0, 0) == 1.0
    assert d.value(1, 0) == pytest.approx(0.99975)
    assert d.value(1000, 7) == pytest.approx(0.99975 ** 1000)  # 0.7788
    assert d.value(10 ** 6, 0) == 0.001  # floor
    p = DQNConfig.paper().epsilon
    assert p.unit == "episode"
    assert p.value(10 ** 6, 0) == 1.0 and p.value(0, 4000) == pytest.approx(0.99975 ** 4000)
    assert p.value(0, 15_000) == pytest.approx(math.exp(15_000 * math.log(0.99975)))  # 0.0235
    f = EpsilonSchedule(kind="fixed", fixed=0.001)
    assert f.value(0, 0) == 0.001 == f.value(123_456, 99)
    r = EpsilonSchedule(kind="random")
    assert r.value(0, 0) == 1.0 == r.value(10 ** 7, 10 ** 4)
    lin = EpsilonSchedule(kind="linear", start=1.0, end=0.05, decay_steps=1000)
    assert [lin.value(s, 0) for s in (0, 500, 1000, 5000)] == pytest.approx([1.0, 0.525, 0.05, 0.05])
    for bad, field in ((dict(kind="sometimes"), "kind"), (dict(unit="hour"), "unit"), (dict(end=1.5), "end"),
                       (dict(decay_steps=0), "decay_steps")):
        with pytest.raises(ValueError, match=f"EpsilonSchedule.{field}"):
            EpsilonSchedule(**bad)


def test_dqn_and_q_learning_share_one_schedule_type_and_read_older_flat_configs():
    assert type(DQNConfig().epsilon) is type(QLearningConfig().epsilon) is EpsilonSchedule
    cfg = DQNConfig(network="mlp", epsilon=EpsilonSchedule(kind="fixed", fixed=0.02))
    assert DQNConfig.from_dict(cfg.to_dict()) == cfg
    # a checkpoint's config as written before EpsilonSchedule: flat epsilon_* fields
    old = {k: v for k, v in cfg.to_dict().items() if k != "epsilon"}
    old.update(epsilon_schedule="fixed", epsilon_start=1.0, epsilon_end=0.05, epsilon_decay_steps=50_000,
               epsilon_decay=0.99975, epsilon_decay_unit="step", epsilon_fixed=0.02)
    assert DQNConfig.from_dict(old) == cfg
    q_old = {"learning_rate": 0.2, "gamma": 0.9, "epsilon_schedule": "linear", "epsilon_start": 1.0,
             "epsilon_end": 0.1, "epsilon_decay_steps": 500, "epsilon_decay": 0.99975, "epsilon_decay_unit": "episode",
             "epsilon_fixed": 0.001, "initial_q": 0.0, "seed": 3}
    q = QLearningConfig.from_dict(q_old)
    assert q.epsilon == EpsilonSchedule(kind="linear", start=1.0, end=0.1, decay_steps=500, unit="episode")
    assert QLearningConfig.from_dict(q.to_dict()) == q
    with pytest.raises(ValueError, match="both 'epsilon' and the older"):
        DQNConfig.from_dict({**cfg.to_dict(), "epsilon_end": 0.1})
    with pytest.raises(ValueError, match="unknown DQNConfig fields"):
        DQNConfig.from_dict({**cfg.to_dict(), "warp_speed": 9})


def test_explore_repeat_repeats_exploratory_actions():
    runs = []
    agent = DQNAgent(spaces.Discrete(6), spaces.Discrete(40), DQNConfig(network="mlp", explore_repeat=5, seed=3))
    acts = [agent.act(0, epsilon=1.0) for _ in range(400)]
    k = 0
    for i in range(1, len(acts) + 1):  # lengths of runs of equal actions
        if i == len(acts) or acts[i] != acts[i - 1]:
            runs.append(i - k)
            k = i
    # runs of 1..5 (two draws of the same action can join: rare with 40 actions), mean ~3
    assert max(runs) <= 10 and sum(r > 5 for r in runs) <= 3 and 2.5 < np.mean(runs) < 3.6
    assert {r for r in runs if r <= 5} == {1, 2, 3, 4, 5}
    # epsilon 0 cancels a pending repeat and acts greedily
    agent.act(0, epsilon=1.0)
    greedy = int(np.argmax(agent.q_values(0)))
    assert all(agent.act(0, epsilon=0.0) == greedy for _ in range(5))
    # end_episode forgets the repeat
    agent.act(0, epsilon=1.0)
    agent.end_episode()
    assert agent._repeat_left == 0
    # the repeat is the env's continue_action of the sampled action (relative survey actions:
    # a sampled turn, then straight on)
    agent.end_episode()
    agent.continue_action = lambda act: 39
    acts = [agent.act(0, epsilon=1.0) for _ in range(200)]
    starts = [i for i in range(1, 200) if acts[i] != 39 and acts[i - 1] == 39]
    assert len(starts) > 20 and acts.count(39) > 100
    # explore_repeat 1 is plain epsilon-greedy: the same draws as before the option existed
    a1 = DQNAgent(spaces.Discrete(6), spaces.Discrete(40), DQNConfig(network="mlp", seed=3))
    rng = np.random.default_rng(3)
    expected = []
    for _ in range(50):
        rng.random()
        expected.append(int(rng.integers(40)))
    assert [a1.act(0, epsilon=1.0) for _ in range(50)] == expected
    with pytest.raises(ValueError, match="explore_repeat"):
        DQNConfig(explore_repeat=0)


class StopEnv(gym.Env):
    """Discrete states 0..3 walked by action 0 (wraps); action 1 stops (terminates) and pays
    ``payoff[state]``, reported beforehand in ``info["declare_reward"]``; truncated after 6 steps."""

    payoff = (-1.0, 0.5, -0.5, 2.0)
    declare_action = 1

    def __init__(self):
        self.observation_space = spaces.Discrete(4)
        self.action_space = spaces.Discrete(2)

    def reset(self, *, seed=None, options=None):
        super().reset(seed=seed)
        self.s, self.t = 0, 0
        return self.s, {"declare_reward": self.payoff[self.s]}

    def step(self, action):
        self.t += 1
        if action == 1:
            return self.s, self.payoff[self.s], True, False, {"declare_reward": self.payoff[self.s]}
        self.s = (self.s + 1) % 4
        return self.s, 0.0, False, self.t >= 6, {"declare_reward": self.payoff[self.s]}


def test_counterfactual_declare_stores_the_stopping_payoff_of_every_state():
    cfg = DQNConfig(network="mlp", counterfactual_declare=True, learning_starts=10_000, seed=0,
                    epsilon=EpsilonSchedule(kind="random"))
    res = train_dqn(StopEnv(), cfg, total_steps=40)
    m = res.memory
    n = len(m)
    real = m.actions[:n] == 0
    cf = (m.actions[:n] == 1) & (m.terminated[:n] == 1.0)
    n_declared = 40 - int(real.sum())  # the real declarations
    assert real.sum() >= 10 and n == 40 + int(real.sum())  # one counterfactual beside every real move
    assert cf.sum() == real.sum() + n_declared
    states = m.obs[""][:n]
    np.testing.assert_array_equal(m.rewards[:n][cf], np.array(StopEnv.payoff, np.float32)[states[cf]])
    np.testing.assert_array_equal(m.next_obs[""][:n][cf], states[cf])
    assert np.all(m.terminated[:n][real] == 0.0)
    # learning from them: the greedy policy walks to state 3 and stops there
    cfg = DQNConfig(network="mlp", mlp_hidden=(32,), counterfactual_declare=True, learning_starts=64,
                    batch_size=32, train_frequency=1, target_update=50, learning_rate=5e-3, seed=0,
                    epsilon=EpsilonSchedule(kind="linear", start=1.0, end=0.1, decay_steps=1_000),
                    gamma=0.9)
    threads = torch.get_num_threads()
    torch.set_num_threads(1)  # a small MLP: one thread is fastest
    try:
        agent = train_dqn(StopEnv(), cfg, total_steps=2_000).agent
    finally:
        torch.set_num_threads(threads)
    q = agent.q_values(3)
    assert int(np.argmax(agent.q_values(3))) == 1 and q[1] == pytest.approx(2.0, abs=0.3)
    assert int(np.argmax(agent.q_values(0))) == 0
    with pytest.raises(ValueError, match="declare_action"):
        train_dqn(ChainEnv(), cfg, total_steps=5)


def test_n_step_returns_and_their_discounts():
    gamma, n = 0.9, 3
    cfg = DQNConfig(network="mlp", n_step=n, gamma=gamma, learning_starts=10_000, seed=0,
                    epsilon=EpsilonSchedule(kind="random"))
    mem = train_dqn(ChainEnv(n=4, limit=7), cfg, total_steps=60).memory
    k = len(mem)
    obs, act, rew, nxt = mem.obs[""][:k], mem.actions[:k], mem.rewards[:k], mem.next_obs[""][:k]
    term, disc = mem.terminated[:k], mem.discounts[:k]
    assert k > 40 and np.all(np.isclose(disc[:, None], [gamma, gamma ** 2, gamma ** 3]).any(axis=1))
    full = np.isclose(disc, gamma ** n)
    assert full.any() and (~full).any()  # n-step ones, and shorter ones at episode ends
    # a full 3-step transition that does not reach the goal costs -0.01 (1 + gamma + gamma^2)
    for i in np.where(full & (term == 0))[0]:
        assert rew[i] == pytest.approx(-0.01 * (1 + gamma + gamma ** 2), abs=1e-6)
    # a transition that ends in the goal: terminal, and its return ends with +1 discounted
    ends = np.where(term == 1.0)[0]
    assert len(ends) and all(nxt[i] == 3 for i in ends)
    for i in ends:
        m = int(round(math.log(disc[i]) / math.log(gamma)))
        assert rew[i] == pytest.approx(-0.01 * sum(gamma ** j for j in range(m - 1)) + gamma ** (m - 1), abs=1e-6)
    # the TD target uses each transition's discount
    agent = DQNAgent(spaces.Discrete(4), spaces.Discrete(2), cfg)
    b = mem.sample(16)
    y = agent.compute_targets(b).numpy()
    with torch.no_grad():
        v = agent.target(network_input(agent.q, spaces.Discrete(4), b.next_obs, "cpu"))
        a_star = agent.q(network_input(agent.q, spaces.Discrete(4), b.next_obs, "cpu")).argmax(1)
        v = v.gather(1, a_star[:, None])[:, 0].numpy()
    np.testing.assert_allclose(y, b.rewards + b.discounts * (1 - b.terminated) * v, rtol=1e-5, atol=1e-6)
    # n_step 1 stores the agent's gamma (NaN) and one-step rewards
    mem1 = train_dqn(ChainEnv(n=4, limit=7), replace(cfg, n_step=1), total_steps=20).memory
    assert np.all(np.isnan(mem1.discounts[:len(mem1)]))
    assert np.all(np.isclose(mem1.rewards[:len(mem1), None], [-0.01, 1.0]).any(axis=1))


def test_paper_config_is_table_iii():
    p = DQNConfig.paper()
    assert (p.learning_rate, p.gamma, p.buffer_size, p.batch_size, p.epsilon.decay, p.target_update,
            p.total_episodes, p.network) == (0.01, 0.99, 50_000, 32, 0.99975, 5, 15_000, "paper")
    assert DQNConfig.paper(epsilon=EpsilonSchedule(kind="fixed")).epsilon.kind == "fixed"
    with pytest.raises(ValueError, match="DQNConfig.epsilon"):
        DQNConfig(epsilon="sometimes")


# --------------------------------------------------------------------------------------------
# Learning
# --------------------------------------------------------------------------------------------


def test_dqn_learns_cartpole_quickly():
    threads = torch.get_num_threads()
    torch.set_num_threads(1)  # a small MLP: one thread is fastest
    cfg = DQNConfig(network="mlp", mlp_hidden=(64, 64), learning_rate=1e-3, batch_size=64, buffer_size=10_000,
                    learning_starts=1_000, train_frequency=2, target_update=250, epsilon=EpsilonSchedule(decay_steps=5_000), seed=0)
    try:
        res = train_dqn(gym.make("CartPole-v1"), cfg, total_steps=8_000)
    finally:
        torch.set_num_threads(threads)
    env = gym.make("CartPole-v1")
    trained = evaluate_agent(env, res.agent, episodes=10).mean()
    random_mean = run_random(env, episodes=20, seed=0).returns.mean()
    # measured: 176 (seeds 0-3 gave 176-256) vs random ~22
    assert random_mean < 40
    print(f"CartPole after 8k steps: {trained:.1f} (random {random_mean:.1f})")
    assert trained > 80, trained


def test_tabular_q_learning_solves_chain():
    env = ChainEnv(n=6, limit=30)
    cfg = QLearningConfig(learning_rate=0.5, gamma=0.95, seed=0,
                          epsilon=EpsilonSchedule(kind="linear", start=1.0, end=0.05, decay_steps=2_000))
    res = train_q_learning(env, cfg, episodes=300)
    policy = res.agent.policy()
    assert all(policy[s] == 1 for s in range(5)), policy  # always right
    assert evaluate_agent(env, res.agent, episodes=3).tolist() == pytest.approx([1.0 - 0.01 * 4] * 3)


def test_dict_observation_end_to_end_and_survey_discretiser():
    env = FakeSurveyEnv()
    cfg = DQNConfig(network="light", batch_size=8, learning_starts=16, train_frequency=4, buffer_size=100,
                    target_update=8, epsilon=EpsilonSchedule(decay_steps=40), image_storage="uint8")
    res = train_dqn(env, cfg, total_steps=48, info_keys=("r_i",))
    assert res.agent.updates == 9 and len(res.history) == 6
    assert all(h["r_i"] == 0.7 for h in res.history)
    # one update of the paper's Table II network on the same observations
    paper = DQNAgent(env.observation_space, env.action_space, DQNConfig.paper())
    loss = paper.update(res.memory.sample(2))
    assert np.isfinite(loss) and not paper.q.training  # back in eval mode (dropout off when acting)
    disc = SurveyDiscretiser(env.observation_space, grid=4, battery_bins=3, n_configs=3, roi_threshold=0.5)
    obs, info = env.reset(seed=0)
    s0 = disc(obs, info)
    s1 = disc(obs, {"r_i": 0.9})
    assert s1 == s0 + 1 and 0 <= s0 < disc.n_states == 288
    tab = train_q_learning(env, QLearningConfig(seed=0), episodes=3)
    assert len(tab.history) == 3 and len(tab.agent.table) >= 1


# --------------------------------------------------------------------------------------------
# Checkpoints and resume
# --------------------------------------------------------------------------------------------


def _small_cfg(**kw) -> DQNConfig:
    base = dict(network="mlp", mlp_hidden=(16,), batch_size=16, learning_starts=50, train_frequency=2,
                buffer_size=500, target_update=20, epsilon=EpsilonSchedule(decay_steps=400), seed=3)
    base.update(kw)
    return DQNConfig(**base)


def test_checkpoint_round_trip_and_config_refusal(tmp_path):
    env = gym.make("CartPole-v1")
    res = train_dqn(env, _small_cfg(), total_steps=300, checkpoint_dir=tmp_path)
    path = res.checkpoint_path
    raw = torch.load(path, weights_only=True)  # only tensors and plain types
    assert raw["counters"]["global_step"] == 300 and raw["config"]["seed"] == 3
    fresh = DQNAgent(env.observation_space, env.action_space, _small_cfg())
    fresh.load(path)
    obs, _ = env.reset(seed=1)
    assert np.allclose(fresh.q_values(obs), res.agent.q_values(obs))
    for a, b in zip(fresh.target.parameters(), res.agent.target.parameters()):
        assert torch.equal(a, b)
    assert (fresh.global_step, fresh.episode, fresh.updates) == (300, res.agent.episode, res.agent.updates)
    assert fresh.rng.random() == res.agent.rng.random()  # exploration RNG restored
    other = DQNAgent(env.observation_space, env.action_space, _small_cfg(learning_rate=1e-2, batch_size=32))
    with pytest.raises(ValueError, match="batch_size.*learning_rate"):
        other.load(path)
    # the budget and the device may change between runs
    DQNAgent(env.observation_space, env.action_space, _small_cfg(total_steps=10 ** 6)).load(path)
    again = DQNAgent.from_checkpoint(path, env.observation_space, env.action_space)
    assert again.config == _small_cfg()
    assert (tmp_path / "episodes.csv").exists()
    # a checkpoint written before EpsilonSchedule (flat epsilon_* fields) still loads and resumes
    ckpt = torch.load(path, weights_only=True)
    eps = ckpt["config"].pop("epsilon")
    ckpt["config"].update({f"epsilon_{'schedule' if k == 'kind' else 'decay_unit' if k == 'unit' else k}": v
                           for k, v in eps.items()})
    old = tmp_path / "old.pt"
    torch.save(ckpt, old)
    legacy = DQNAgent.from_checkpoint(old, env.observation_space, env.action_space)
    assert legacy.config == _small_cfg() and np.allclose(legacy.q_values(obs), res.agent.q_values(obs))
    DQNAgent(env.observation_space, env.action_space, _small_cfg()).load(old)


def test_resume_continues_step_count_and_schedule(tmp_path):
    env = gym.make("CartPole-v1")
    cfg = _small_cfg()

    def interrupt(record, info, agent):
        if record["episode"] == 8:
            raise KeyboardInterrupt

    with pytest.raises(KeyboardInterrupt):
        train_dqn(env, cfg, total_steps=2_000, callback=interrupt, checkpoint_dir=tmp_path, checkpoint_every=5)
    # interrupted inside episode 8's callback: episode 8 was never logged, so the checkpoint
    # claims the 7 logged episodes (episode 8's steps stay counted)
    saved = torch.load(tmp_path / "last.pt", weights_only=True)["counters"]
    assert saved["episode"] == 7
    res = train_dqn(env, cfg, total_steps=1_000, checkpoint_dir=tmp_path)
    assert res.resumed_from_episode == 7
    assert res.agent.global_step == 1_000
    h = res.history
    assert [r["episode"] for r in h] == list(range(1, len(h) + 1))  # the log continues without gaps
    assert h[7]["step"] == saved["global_step"] + h[7]["length"]     # steps continue from the checkpoint
    assert h[7]["epsilon"] == pytest.approx(cfg.epsilon.value(h[7]["step"] - 1, 7))  # schedule continues
    # no replay in the checkpoint: updates pause until D holds learning_starts fresh transitions
    assert res.agent.updates > saved["updates"]
    # a later call with the same budget has nothing left to do
    assert train_dqn(env, cfg, total_steps=1_000, checkpoint_dir=tmp_path).agent.global_step == 1_000


def test_stop_training_and_replay_checkpoint(tmp_path):
    env = gym.make("CartPole-v1")
    cfg = _small_cfg(checkpoint_replay=True)

    def stop(record, info, agent):
        if record["episode"] == 3:
            raise StopTraining
        return {"double_return": 2 * record["return"]}

    res = train_dqn(env, cfg, episodes=100, callback=stop, checkpoint_dir=tmp_path)
    assert len(res.history) == 3 and res.history[0]["double_return"] == 2 * res.history[0]["return"]
    resumed = train_dqn(env, cfg, episodes=4, checkpoint_dir=tmp_path)
    assert len(resumed.memory) == len(res.memory) + resumed.history[-1]["length"]


def test_polyak_target_update_moves_the_target_by_tau():
    cfg = replace(_small_cfg(), tau=0.25)
    env = gym.make("CartPole-v1")
    agent = DQNAgent(env.observation_space, env.action_space, cfg)
    with torch.no_grad():
        for p in agent.q.parameters():
            p.add_(1.0)  # the online net moves away from the target
    before = [t.clone() for t in agent.target.parameters()]
    agent.sync_target()
    for t0, t1, p in zip(before, agent.target.parameters(), agent.q.parameters()):
        torch.testing.assert_close(t1, 0.75 * t0 + 0.25 * p)
    hard = DQNAgent(env.observation_space, env.action_space, replace(cfg, tau=1.0))
    hard.sync_target()
    for t, p in zip(hard.target.parameters(), hard.q.parameters()):
        assert torch.equal(t, p)


def test_gradient_steps_and_episode_target_updates_are_counted(monkeypatch):
    syncs = []
    monkeypatch.setattr(DQNAgent, "sync_target", lambda self: syncs.append((self.global_step, self.episode)))
    env = ChainEnv(n=4, limit=10)
    cfg = replace(_small_cfg(), learning_starts=20, train_frequency=4, gradient_steps=3, target_update=2,
                  target_update_unit="episode")
    res = train_dqn(env, cfg, total_steps=200)
    a = res.agent
    rounds = sum(1 for s in range(cfg.learning_starts, a.global_step + 1) if s % cfg.train_frequency == 0)
    assert a.updates == 3 * rounds  # three Adam steps per training round
    eps = [e for _, e in syncs]
    assert eps == list(range(2, a.episode + 1, 2))  # the target follows every 2nd finished episode
