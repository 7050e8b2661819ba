"""One discrete action for the agent, one airflow level per zone for the building."""

from __future__ import annotations

import torch
from torchrl.data import Categorical
from torchrl.envs import Transform

from torchrl_hvac import keys


class JointAction(Transform):
    """Exposes the mⁿ joint airflow settings as one categorical action.

    The agent's action ``a`` in ``[0, mⁿ)`` means zone ``i`` gets level ``(a // mⁱ) % m``
    (zone 1 is the least significant digit). The paper's DQN has 16 outputs: 4 zones × 2
    levels. With it, TorchRL's stock ``QValueActor`` and ``DQNLoss`` work unchanged.

    With ``shared`` the agent has m actions, and every zone takes the one it picks: a
    building-wide setpoint (or airflow level), as a BMS schedule sets one for all its zones.
    The building still gets one level per zone.

    Args:
        n_zones: n.
        levels: m. Defaults to ``2``.
        shared: one action for every zone, ``a`` in ``[0, m)``. Defaults to ``False``.

    Examples:
        >>> import torch
        >>> from torchrl_hvac.transforms import JointAction
        >>> JointAction(4).to_levels(torch.tensor([0, 1, 6, 15]))
        tensor([[0, 0, 0, 0],
                [1, 0, 0, 0],
                [0, 1, 1, 0],
                [1, 1, 1, 1]])
        >>> JointAction(4, shared=True).to_levels(torch.tensor([0, 1]))
        tensor([[0, 0, 0, 0],
                [1, 1, 1, 1]])
    """

    def __init__(self, n_zones: int, levels: int = 2, *, shared: bool = False):
        if n_zones < 1 or levels < 2:
            raise ValueError(
                f"JointAction needs n_zones >= 1 and levels >= 2, got {n_zones}, {levels}"
            )
        if not isinstance(shared, bool):
            raise ValueError(f"JointAction's shared must be True or False, got {shared!r}")
        super().__init__(in_keys_inv=[keys.ACTION], out_keys_inv=[keys.ACTION])
        self.n_zones, self.levels, self.shared = int(n_zones), int(levels), shared
        self.register_buffer("radix", levels ** torch.arange(n_zones))

    @property
    def n_actions(self) -> int:
        return self.levels if self.shared else self.levels**self.n_zones

    def to_levels(self, action: torch.Tensor) -> torch.Tensor:
        """Joint actions ``[*B]`` to per-zone levels ``[*B, n]``."""
        action = action.long().unsqueeze(-1)
        if self.shared:
            return action.expand(*action.shape[:-1], self.n_zones).contiguous()
        return (action // self.radix) % self.levels

    def to_joint(self, levels: torch.Tensor) -> torch.Tensor:
        """Per-zone levels ``[*B, n]`` to joint actions ``[*B]`` (shared: levels every zone
        has, or a clear error)."""
        levels = levels.long()
        if self.shared:
            if not bool((levels == levels[..., :1]).all()):
                raise ValueError(
                    "a shared action gives every zone the same level; these levels differ "
                    "between zones"
                )
            return levels[..., 0]
        return (levels * self.radix).sum(-1)

    def _inv_apply_transform(self, action: torch.Tensor) -> torch.Tensor:
        return self.to_levels(action)

    def transform_input_spec(self, input_spec):
        env_spec = input_spec["full_action_spec", keys.ACTION]
        if env_spec.shape[-1] != self.n_zones or env_spec.space.n != self.levels:
            raise ValueError(
                f"JointAction({self.n_zones}, {self.levels}{', shared' if self.shared else ''}) "
                "does not fit an env action of shape "
                f"{tuple(env_spec.shape)} with {env_spec.space.n} levels"
            )
        input_spec["full_action_spec", keys.ACTION] = Categorical(
            n=self.n_actions, shape=env_spec.shape[:-1], dtype=torch.int64
        )
        return input_spec
