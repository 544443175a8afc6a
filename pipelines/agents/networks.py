"""Q-networks for Box (vector or image), Discrete and Dict observation spaces.

Every network maps an observation batch to Q-values ``(batch, n_actions)``. It is an encoder
(observation -> feature vector) followed by a :class:`QHead` (plain, or dueling: Q = V + A -
mean(A)). :func:`make_q_network` picks the encoder from the observation space and ``kind``:

- ``"mlp"``: every input flattened and concatenated, then ``Linear + ReLU`` layers (default
  ``(120, 84)``, CleanRL's CartPole network) and a linear head. Works on any supported space.
- ``"light"`` (needs an image): three strided convolutions on the image
  (c1 k5 s2 -> c2 k3 s2 -> c3 k3 s2, ReLU, 64 x 64 -> 8 x 8; channels (c1, c2, c3) default
  (32, 64, 64), ``conv_channels``), average-pooled to 4 x 4 and a ``Linear(16 c3, 128)``; the vector part of a Dict observation goes through its own
  ``Linear(d, 64) + ReLU``; both are concatenated and a ``Linear(., 128) + ReLU`` head gives the
  Q-values. About 0.2 M parameters for the survey observation.
- ``"paper"`` (needs an image): the paper's Table II Q-network, faithfully: Conv2D(256, k3) +
  ReLU -> MaxPool(2) -> Dropout(0.5) -> Conv2D(256, k3) + ReLU -> MaxPool(2) -> Flatten ->
  Dense(|A|). The table gives no padding and no stride for these two layers, so they are
  Keras's defaults (``padding="valid"``, stride 1); the arithmetic then gives exactly the table's
  flatten size for a 64 x 64 input: 64 -> conv 62 -> pool 31 -> conv 29 -> pool 14, and
  14 x 14 x 256 = 50,176 (a 65 x 65 input gives the same; "same" padding would give
  16 x 16 x 256 = 65,536, so the table implies valid padding). Table II's "Output shape: 1024"
  beside Flatten belongs to the classifier column (4 x 4 x 64), and the DQN column has no hidden
  dense layer: Flatten(50,176) -> Dense(|A|) (3.0 M parameters for |A| = 48). The paper's state
  is the B-scan only; for a Dict observation the raw vector part is concatenated to the 50,176
  features before the final Dense layer (our addition: the platform state has to reach the
  network somehow; it adds ``d x |A|`` weights). Dropout acts in training mode only: the agent
  computes targets and picks actions with the networks in eval mode.
- ``"auto"``: ``"light"`` when the space has an image, else ``"mlp"``.

Spaces:

- ``Box`` with 1 dimension (or any shape, for ``"mlp"``): a vector.
- ``Box`` with 2 dimensions ``(H, W)`` or 3 dimensions: an image. 3-D images are channel-first
  ``(C, H, W)``; a shape whose last axis is 1, 3 or 4 and whose first is not is taken as
  channel-last ``(H, W, C)`` (Gymnasium's Atari convention) and transposed.
- ``Discrete(n)``: one-hot encoded to a vector of n.
- ``Dict`` of the above with at most one image entry: the image goes to the CNN, all other
  entries (sorted by key) are flattened and concatenated into one vector. The survey env's
  ``{"bscan": (1, 64, 64), "platform": (d,)}`` is the case this was written for.

``uint8`` Box observations are divided by 255 on the way in (:func:`obs_to_tensor`); float
observations are passed as they are (the survey B-scan is already in [0, 1]).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np
import torch
from gymnasium import spaces
from torch import nn

from pipelines.config import NETWORK_KINDS


# --------------------------------------------------------------------------------------------
# Observation layout
# --------------------------------------------------------------------------------------------


@dataclass(frozen=True)
class ObsLayout:
    """Where the image and the vector of an observation space are.

    image_key: key of the image entry of a Dict space, ``""`` for a Box image, None if no image.
    image_shape: the image's channel-first shape (C, H, W) after :func:`obs_to_tensor`.
    channels_last: whether the stored image is (H, W, C) and must be transposed.
    vector_keys: Dict keys (sorted) that make up the vector; ``("",)`` for a Box/Discrete vector.
    vector_dim: total length of the vector part (0 if none).
    """

    image_key: str | None
    image_shape: tuple[int, int, int] | None
    channels_last: bool
    vector_keys: tuple[str, ...]
    vector_dim: int


def _is_image(space: spaces.Space) -> bool:
    return isinstance(space, spaces.Box) and len(space.shape) in (2, 3)


def _image_shape(shape: tuple[int, ...]) -> tuple[tuple[int, int, int], bool]:
    """(C, H, W) of a 2-D or 3-D image shape and whether it was channel-last."""
    if len(shape) == 2:
        return (1, shape[0], shape[1]), False
    c0, _, c2 = shape
    if c2 in (1, 3, 4) and c0 not in (1, 3, 4):
        return (shape[2], shape[0], shape[1]), True
    return (shape[0], shape[1], shape[2]), False


def _flat_dim(space: spaces.Space) -> int:
    if isinstance(space, spaces.Discrete):
        return int(space.n)
    if isinstance(space, spaces.Box):
        return int(np.prod(space.shape, dtype=np.int64))
    raise TypeError(f"unsupported observation sub-space {space!r}: use Box or Discrete entries")


def check_space(space: spaces.Space) -> None:
    """Raise TypeError unless ``space`` is one the agents support (Box, Discrete, Dict of those)."""
    if isinstance(space, spaces.Dict):
        if not space.spaces:
            raise TypeError("empty Dict observation space")
        for key, sub in space.spaces.items():
            if not isinstance(sub, (spaces.Box, spaces.Discrete)):
                raise TypeError(f"unsupported entry {key!r} of the Dict observation space: {sub!r} "
                                "(only Box and Discrete entries are supported)")
        return
    if not isinstance(space, (spaces.Box, spaces.Discrete)):
        raise TypeError(f"unsupported observation space {space!r}: use Box, Discrete or a Dict of those")


def obs_layout(space: spaces.Space, use_image: bool = True) -> ObsLayout:
    """The :class:`ObsLayout` of a supported space. ``use_image=False`` treats everything as a
    vector (the ``"mlp"`` network)."""
    check_space(space)
    if isinstance(space, spaces.Dict):
        images = [k for k, s in space.spaces.items() if _is_image(s)] if use_image else []
        if len(images) > 1:
            raise TypeError(f"Dict observation with several image entries {images}: only one is supported")
        image_key = images[0] if images else None
        vec_keys = tuple(sorted(k for k in space.spaces if k != image_key))
        dim = sum(_flat_dim(space.spaces[k]) for k in vec_keys)
        shape, last = _image_shape(space.spaces[image_key].shape) if image_key else (None, False)
        return ObsLayout(image_key, shape, last, vec_keys, dim)
    if use_image and _is_image(space):
        shape, last = _image_shape(space.shape)
        return ObsLayout("", shape, last, (), 0)
    return ObsLayout(None, None, False, ("",), _flat_dim(space))


def _sub(space: spaces.Space, key: str) -> spaces.Space:
    return space if key == "" else space.spaces[key]


def _as_float(space: spaces.Space, x: Any, device: torch.device) -> torch.Tensor:
    """One entry of a batch (batch, *shape) as float32 on ``device`` (uint8 scaled by 1/255,
    Discrete one-hot)."""
    if isinstance(space, spaces.Discrete):
        idx = torch.as_tensor(np.asarray(x, dtype=np.int64) - int(space.start), device=device)
        return nn.functional.one_hot(idx.reshape(-1), int(space.n)).float()
    t = torch.as_tensor(np.asarray(x), device=device)
    if t.dtype == torch.uint8:
        return t.float().div_(255.0)
    return t.float()


def obs_to_tensor(space: spaces.Space, obs: Any, device: torch.device | str = "cpu",
                  batched: bool = True) -> dict[str, torch.Tensor]:
    """A batch of observations (numpy, as stored by the replay memory or stacked from the env) as
    the network input: ``{"image": (B, C, H, W)?, "vector": (B, d)?}`` float32 tensors.
    ``batched=False`` adds the batch axis to a single observation."""
    device = torch.device(device)
    lay = obs_layout(space, use_image=True)
    return _encode(space, lay, obs, device, batched)


def _encode(space: spaces.Space, lay: ObsLayout, obs: Any, device: torch.device,
            batched: bool) -> dict[str, torch.Tensor]:
    def get(key: str):
        v = obs if key == "" else obs[key]
        v = np.asarray(v)
        return v[None] if not batched else v

    out: dict[str, torch.Tensor] = {}
    if lay.image_key is not None:
        img = _as_float(_sub(space, lay.image_key), get(lay.image_key), device)
        if lay.channels_last:
            img = img.permute(0, 3, 1, 2)
        out["image"] = img.reshape(img.shape[0], *lay.image_shape)
    if lay.vector_keys:
        parts = []
        for k in lay.vector_keys:
            v = _as_float(_sub(space, k), get(k), device)
            parts.append(v.reshape(v.shape[0], -1))
        out["vector"] = torch.cat(parts, dim=1)
    return out


# --------------------------------------------------------------------------------------------
# Building blocks
# --------------------------------------------------------------------------------------------


def mlp(in_dim: int, hidden: tuple[int, ...]) -> nn.Sequential:
    """``Linear + ReLU`` layers of widths ``hidden`` (empty: identity)."""
    layers: list[nn.Module] = []
    for h in hidden:
        layers += [nn.Linear(in_dim, h), nn.ReLU()]
        in_dim = h
    return nn.Sequential(*layers)


class QHead(nn.Module):
    """Features -> Q-values. ``hidden`` ReLU layers then a linear output of ``n_actions``; with
    ``dueling`` two such streams, a value V (1 output) and an advantage A (``n_actions``), and
    Q = V + A - mean_a(A) (Wang et al. 2016, eq. 9)."""

    def __init__(self, in_features: int, n_actions: int, hidden: tuple[int, ...] = (), dueling: bool = False):
        super().__init__()
        self.dueling = dueling
        width = hidden[-1] if hidden else in_features
        self.advantage = nn.Sequential(mlp(in_features, hidden), nn.Linear(width, n_actions))
        self.value = nn.Sequential(mlp(in_features, hidden), nn.Linear(width, 1)) if dueling else None

    def forward(self, features: torch.Tensor) -> torch.Tensor:
        a = self.advantage(features)
        if self.value is None:
            return a
        v = self.value(features)
        return v + a - a.mean(dim=1, keepdim=True)


class MLPEncoder(nn.Module):
    """All inputs flattened and concatenated (a layout built with ``use_image=False``), then
    ``Linear + ReLU`` layers."""

    def __init__(self, layout: ObsLayout, hidden: tuple[int, ...]):
        super().__init__()
        in_dim = layout.vector_dim
        self.body = mlp(in_dim, hidden)
        self.out_features = hidden[-1] if hidden else in_dim

    def forward(self, x: dict[str, torch.Tensor]) -> torch.Tensor:
        return self.body(x["vector"])


class LightEncoder(nn.Module):
    """Three strided convolutions on the image (+ a small MLP on the vector part)."""

    def __init__(self, layout: ObsLayout, image_features: int = 128, vector_features: int = 64,
                 channels: tuple[int, int, int] = (32, 64, 64)):
        super().__init__()
        c = layout.image_shape[0]
        if len(channels) != 3 or min(int(k) for k in channels) < 1:
            raise ValueError(f"the light network needs three positive channel counts (got {channels})")
        c1, c2, c3 = (int(k) for k in channels)
        self.cnn = nn.Sequential(
            nn.Conv2d(c, c1, kernel_size=5, stride=2, padding=2), nn.ReLU(),   # 64 -> 32
            nn.Conv2d(c1, c2, kernel_size=3, stride=2, padding=1), nn.ReLU(),  # 32 -> 16
            nn.Conv2d(c2, c3, kernel_size=3, stride=2, padding=1), nn.ReLU(),  # 16 -> 8
            nn.AdaptiveAvgPool2d(4), nn.Flatten(),                             # 4 x 4 x c3 (1024 for 64)
            nn.Linear(c3 * 16, image_features), nn.ReLU(),
        )
        self.vec = mlp(layout.vector_dim, (vector_features,)) if layout.vector_dim else None
        self.out_features = image_features + (vector_features if self.vec is not None else 0)

    def forward(self, x: dict[str, torch.Tensor]) -> torch.Tensor:
        f = self.cnn(x["image"])
        if self.vec is not None:
            f = torch.cat([f, self.vec(x["vector"])], dim=1)
        return f


class PaperEncoder(nn.Module):
    """Table II's convolutional trunk (valid padding, stride 1) + the raw vector part, if any."""

    def __init__(self, layout: ObsLayout, filters: int = 256, dropout: float = 0.5):
        super().__init__()
        c, h, w = layout.image_shape
        self.cnn = nn.Sequential(
            nn.Conv2d(c, filters, kernel_size=3), nn.ReLU(),        # 64 -> 62
            nn.MaxPool2d(2),                                        # 31
            nn.Dropout(dropout),
            nn.Conv2d(filters, filters, kernel_size=3), nn.ReLU(),  # 29
            nn.MaxPool2d(2),                                        # 14
            nn.Flatten(),                                           # 14 x 14 x 256 = 50,176
        )
        self.flatten_features = paper_flatten_size(h, w, filters)
        if self.flatten_features <= 0:
            raise ValueError(f"image {h} x {w} is too small for the paper's Q-network (needs >= 10 x 10)")
        self.vector_dim = layout.vector_dim
        self.out_features = self.flatten_features + self.vector_dim

    def forward(self, x: dict[str, torch.Tensor]) -> torch.Tensor:
        f = self.cnn(x["image"])
        if self.vector_dim:
            f = torch.cat([f, x["vector"]], dim=1)
        return f


def paper_flatten_size(h: int, w: int, filters: int = 256) -> int:
    """Flatten size of the paper's trunk for an h x w image: ((h-2)//2 - 2)//2 per axis x filters
    (50,176 for 64 x 64)."""
    def side(n: int) -> int:
        return ((n - 2) // 2 - 2) // 2
    return max(side(h), 0) * max(side(w), 0) * filters


class QNetwork(nn.Module):
    """encoder -> :class:`QHead`. ``forward`` takes the dict of :func:`obs_to_tensor`."""

    def __init__(self, encoder: nn.Module, head: QHead, kind: str):
        super().__init__()
        self.encoder = encoder
        self.head = head
        self.kind = kind

    def forward(self, x: dict[str, torch.Tensor]) -> torch.Tensor:
        return self.head(self.encoder(x))


def resolve_kind(observation_space: spaces.Space, kind: str) -> str:
    """``"auto"`` -> ``"light"`` if the space has an image, else ``"mlp"``; checks the name."""
    if kind not in NETWORK_KINDS:
        raise ValueError(f"unknown network kind {kind!r}; choose one of {NETWORK_KINDS}")
    has_image = obs_layout(observation_space).image_key is not None
    if kind == "auto":
        return "light" if has_image else "mlp"
    if kind in ("light", "paper") and not has_image:
        raise ValueError(f"network kind {kind!r} needs an image observation (a 2-D/3-D Box or a Dict with one); "
                         f"{observation_space!r} has none: use kind='mlp'")
    return kind


def make_q_network(observation_space: spaces.Space, n_actions: int, kind: str = "light", dueling: bool = False,
                   mlp_hidden: tuple[int, ...] = (120, 84), head_hidden: tuple[int, ...] = (128,),
                   conv_channels: tuple[int, int, int] = (32, 64, 64)) -> QNetwork:
    """The Q-network of ``kind`` (``"light"``, ``"paper"``, ``"mlp"`` or ``"auto"``) for
    ``observation_space`` and ``n_actions`` discrete actions (module docstring).

    mlp_hidden: widths of the ``"mlp"`` encoder (its head is linear).
    head_hidden: hidden widths of the ``"light"`` head (the ``"paper"`` head is linear, as Table II).
    conv_channels: output channels of the ``"light"`` network's three convolutions.
    dueling: value + advantage streams in the head.
    """
    kind = resolve_kind(observation_space, kind)
    if n_actions < 1:
        raise ValueError(f"n_actions must be >= 1, got {n_actions}")
    if kind == "mlp":
        enc: nn.Module = MLPEncoder(obs_layout(observation_space, use_image=False), tuple(mlp_hidden))
        hidden: tuple[int, ...] = ()
    elif kind == "light":
        enc = LightEncoder(obs_layout(observation_space), channels=tuple(conv_channels))
        hidden = tuple(head_hidden)
    else:
        enc = PaperEncoder(obs_layout(observation_space))
        hidden = ()
    return QNetwork(enc, QHead(enc.out_features, n_actions, hidden, dueling), kind)


def network_input(net: QNetwork, observation_space: spaces.Space, obs: Any, device: torch.device | str,
                  batched: bool = True) -> dict[str, torch.Tensor]:
    """:func:`obs_to_tensor` with the layout the network was built for (``"mlp"`` flattens
    images into the vector)."""
    lay = obs_layout(observation_space, use_image=net.kind != "mlp")
    return _encode(observation_space, lay, obs, torch.device(device), batched)


def count_parameters(net: nn.Module) -> int:
    """Number of trainable parameters."""
    return sum(p.numel() for p in net.parameters() if p.requires_grad)
