"""Replay memory D of capacity L (Algorithm 1, line 1): a ring buffer of transitions
(obs, action, reward, next_obs, terminated) in preallocated numpy arrays, sampled uniformly.

- Observation spaces: Box (any shape), Discrete, or a Dict of those; each entry gets its own
  arrays for ``obs`` and ``next_obs`` of shape ``(L, *shape)``. Storing ``next_obs`` apart
  (rather than as the next slot's ``obs``) doubles the observation memory but keeps every
  transition self-contained, so the last transition of a truncated episode keeps its real
  final observation, whatever the next episode's reset returns.
- Images (Box entries with 2 or 3 dimensions and a float dtype) are stored as ``image_storage``:
  ``"float16"`` (the default: half the memory of float32, relative error <= 2^-11, about
  5e-4 at 1.0), ``"uint8"`` (a quarter; the value is quantised to 256 levels between the Box's
  ``low`` and ``high``, which must be finite, so an error <= (high - low) / 510: 0.002 for a
  B-scan in [0, 1]) or ``"float32"`` (exact). ``uint8`` Box entries are always stored as they
  are. Vectors keep the space's dtype. For L = 5e4 survey transitions (a 1 x 64 x 64 B-scan):
  0.8 GB in float16, 0.4 GB in uint8, 1.6 GB in float32 (the numpy arrays are allocated lazily
  by the OS, so memory grows as the buffer fills).
- ``sample(B)`` draws B indices uniformly with replacement from the filled part (as CleanRL and
  stable-baselines3 do) with its own seeded ``numpy.random.Generator``, and returns a
  :class:`Batch` of float32 observations (images decoded back to float32).
- ``state_dict()`` / ``load_state_dict()`` give the contents and the generator state as plain
  numpy arrays / dicts, for callers that want to checkpoint the memory (the DQN trainer does so
  only when ``DQNConfig.checkpoint_replay`` is set).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np
from gymnasium import spaces

from .networks import check_space
from pipelines.config import IMAGE_STORAGE



@dataclass
class Batch:
    """A minibatch. ``obs`` / ``next_obs``: an array (B, *shape) for a Box/Discrete space, a dict
    of such arrays for a Dict space. actions: int64 (B,), 0-based (``Discrete.start`` removed);
    rewards: float32 (B,); terminated: float32 (B,), 1.0 where the episode *terminated* at this
    transition (never for a truncation: a truncated transition bootstraps). discounts: float32
    (B,) or None: the discount of each transition's bootstrap term (gamma ** k for a k-step
    return), NaN (or None for all) = the agent's gamma."""

    obs: Any
    actions: np.ndarray
    rewards: np.ndarray
    next_obs: Any
    terminated: np.ndarray
    discounts: np.ndarray | None = None

    def __len__(self) -> int:
        return int(self.actions.shape[0])


class _Field:
    """Storage of one observation entry: dtype, shape and the float <-> stored codec."""

    def __init__(self, key: str, space: spaces.Space, image_storage: str):
        self.key = key
        self.space = space
        self.quantise = False
        if isinstance(space, spaces.Discrete):
            self.shape: tuple[int, ...] = ()
            self.dtype = np.dtype(np.int64)
            self.out_dtype = np.dtype(np.int64)
            return
        self.shape = tuple(space.shape)
        is_image = len(self.shape) in (2, 3) and np.issubdtype(space.dtype, np.floating)
        self.out_dtype = np.dtype(space.dtype) if space.dtype == np.uint8 else np.dtype(np.float32)
        if not is_image:
            self.dtype = np.dtype(space.dtype)
        elif image_storage == "float16":
            self.dtype = np.dtype(np.float16)
        elif image_storage == "float32":
            self.dtype = np.dtype(np.float32)
        else:  # uint8
            low = np.broadcast_to(np.asarray(space.low, np.float64), self.shape)
            high = np.broadcast_to(np.asarray(space.high, np.float64), self.shape)
            if not (np.all(np.isfinite(low)) and np.all(np.isfinite(high))):
                raise ValueError(f"image_storage='uint8' needs finite Box bounds; entry {key or 'obs'!r} "
                                 "has infinite ones: use 'float16'")
            self.dtype = np.dtype(np.uint8)
            self.quantise = True
            self.low = low.astype(np.float32)
            self.scale = np.where(high > low, (high - low) / 255.0, 1.0).astype(np.float32)

    def encode(self, x: Any) -> np.ndarray:
        x = np.asarray(x)
        if self.quantise:
            q = np.rint((x.astype(np.float32) - self.low) / self.scale)
            return np.clip(q, 0, 255).astype(np.uint8)
        return x.astype(self.dtype, copy=False)

    def decode(self, x: np.ndarray) -> np.ndarray:
        if self.quantise:
            return x.astype(np.float32) * self.scale + self.low
        return x.astype(self.out_dtype, copy=False)


class ReplayMemory:
    """Ring buffer of the latest ``capacity`` transitions (module docstring).

    Parameters: observation_space (Box, Discrete or Dict of those); capacity L; seed of the
    sampling generator; image_storage ("float16", "uint8" or "float32").
    """

    def __init__(self, observation_space: spaces.Space, capacity: int, seed: int = 0, image_storage: str = "float16"):
        check_space(observation_space)
        if capacity < 1:
            raise ValueError(f"capacity must be >= 1, got {capacity}")
        if image_storage not in IMAGE_STORAGE:
            raise ValueError(f"image_storage must be one of {IMAGE_STORAGE}, got {image_storage!r}")
        self.observation_space = observation_space
        self.capacity = int(capacity)
        self.is_dict = isinstance(observation_space, spaces.Dict)
        items = observation_space.spaces.items() if self.is_dict else [("", observation_space)]
        self.fields = [_Field(k, s, image_storage) for k, s in items]
        self.obs = {f.key: np.empty((self.capacity, *f.shape), f.dtype) for f in self.fields}
        self.next_obs = {f.key: np.empty((self.capacity, *f.shape), f.dtype) for f in self.fields}
        self.actions = np.empty(self.capacity, np.int64)
        self.rewards = np.empty(self.capacity, np.float32)
        self.terminated = np.empty(self.capacity, np.float32)
        self.discounts = np.full(self.capacity, np.nan, np.float32)
        self.pos = 0      # next slot to write
        self.size = 0     # filled slots
        self.rng = np.random.default_rng(seed)

    def __len__(self) -> int:
        return self.size

    @property
    def nbytes(self) -> int:
        """Bytes of the preallocated arrays (all of it, filled or not)."""
        arrays = (list(self.obs.values()) + list(self.next_obs.values())
                  + [self.actions, self.rewards, self.terminated, self.discounts])
        return int(sum(a.nbytes for a in arrays))

    def add(self, obs: Any, action: int, reward: float, next_obs: Any, terminated: bool,
            discount: float | None = None) -> None:
        """Store one transition, overwriting the oldest when full. ``action`` is 0-based;
        ``terminated`` is the env's ``terminated`` flag only (pass False on truncation, with the
        real final observation as ``next_obs``); ``discount``: the bootstrap's discount (an
        n-step return's gamma ** n; None = the agent's gamma)."""
        i = self.pos
        for f in self.fields:
            self.obs[f.key][i] = f.encode(obs[f.key] if self.is_dict else obs)
            self.next_obs[f.key][i] = f.encode(next_obs[f.key] if self.is_dict else next_obs)
        self.actions[i] = int(action)
        self.rewards[i] = float(reward)
        self.terminated[i] = 1.0 if terminated else 0.0
        self.discounts[i] = np.nan if discount is None else float(discount)
        self.pos = (i + 1) % self.capacity
        self.size = min(self.size + 1, self.capacity)

    def _gather(self, store: dict[str, np.ndarray], idx: np.ndarray) -> Any:
        out = {f.key: f.decode(store[f.key][idx]) for f in self.fields}
        return out if self.is_dict else out[""]

    def sample(self, batch_size: int) -> Batch:
        """``batch_size`` transitions drawn uniformly with replacement from the filled part."""
        if self.size == 0:
            raise ValueError("cannot sample from an empty replay memory")
        idx = self.rng.integers(0, self.size, size=int(batch_size))
        return Batch(
            obs=self._gather(self.obs, idx),
            actions=self.actions[idx].copy(),
            rewards=self.rewards[idx].copy(),
            next_obs=self._gather(self.next_obs, idx),
            terminated=self.terminated[idx].copy(),
            discounts=self.discounts[idx].copy(),
        )

    # ---- persistence (optional) ---------------------------------------------------------

    def state_dict(self) -> dict[str, Any]:
        """Filled contents (in storage dtype), write position and sampler state, as numpy arrays
        and plain values."""
        n = self.size
        d: dict[str, Any] = {"capacity": self.capacity, "pos": self.pos, "size": n,
                             "rng": self.rng.bit_generator.state,
                             "actions": self.actions[:n].copy(), "rewards": self.rewards[:n].copy(),
                             "terminated": self.terminated[:n].copy(), "discounts": self.discounts[:n].copy()}
        for f in self.fields:
            d[f"obs/{f.key}"] = self.obs[f.key][:n].copy()
            d[f"next_obs/{f.key}"] = self.next_obs[f.key][:n].copy()
        return d

    def load_state_dict(self, d: dict[str, Any]) -> None:
        """Restore from :meth:`state_dict` (same space, capacity and storage)."""
        if int(d["capacity"]) != self.capacity:
            raise ValueError(f"replay state has capacity {int(d['capacity'])}, this memory {self.capacity}")
        n = int(d["size"])
        for f in self.fields:
            a = np.asarray(d[f"obs/{f.key}"])
            if a.dtype != f.dtype or a.shape[1:] != f.shape:
                raise ValueError(f"replay state entry {f.key or 'obs'!r} is {a.dtype}{a.shape[1:]}, "
                                 f"expected {f.dtype}{f.shape}")
            self.obs[f.key][:n] = a
            self.next_obs[f.key][:n] = np.asarray(d[f"next_obs/{f.key}"])
        self.actions[:n] = d["actions"]
        self.rewards[:n] = d["rewards"]
        self.terminated[:n] = d["terminated"]
        self.discounts[:n] = d["discounts"] if "discounts" in d else np.nan
        self.size, self.pos = n, int(d["pos"])
        self.rng.bit_generator.state = d["rng"]
