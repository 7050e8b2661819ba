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

    Args:
        n_zones: n.
        levels: m. Defaults to ``2``.

    Examples:
        >>> import torch
        >>> from torchrl_hvac.transforms import JointAction
        >>> JointAction(4).to_levels(torch.tensor([0, 1, 6, 15]))
        tensor([[0, 0, 0, 0],
                [1, 0, 0, 0],
                [0, 1, 1, 0],
                [1, 1, 1, 1]])
    """

    def __init__(self, n_zones: int, levels: int = 2):
        if n_zones < 1 or levels < 2:
            raise ValueError(
                f"JointAction needs n_zones >= 1 and levels >= 2, got {n_zones}, {levels}"
            )
        super().__init__(in_keys_inv=[keys.ACTION], out_keys_inv=[keys.ACTION])
        self.n_zones, self.levels = int(n_zones), int(levels)
        self.register_buffer("radix", levels ** torch.arange(n_zones))

    @property
    def n_actions(self) -> int:
        return self.levels**self.n_zones

    def to_levels(self, action: torch.Tensor) -> torch.Tensor:
        """Joint actions ``[*B]`` to per-zone levels ``[*B, n]``."""
        return (action.long().unsqueeze(-1) // self.radix) % self.levels

    def to_joint(self, levels: torch.Tensor) -> torch.Tensor:
        """Per-zone levels ``[*B, n]`` to joint actions ``[*B]``."""
        return (levels.long() * self.radix).sum(-1)

    def _inv_apply_transform(self, action: torch.Tensor) -> torch.Tensor:
        return self.to_levels(action)

    def transform_input_spec(self, input_spec):
        env_spec = input_spec["full_action_spec", keys.ACTION]
        if env_spec.shape[-1] != self.n_zones or env_spec.space.n != self.levels:
            raise ValueError(
                f"JointAction({self.n_zones}, {self.levels}) does not fit an env action of shape "
                f"{tuple(env_spec.shape)} with {env_spec.space.n} levels"
            )
        input_spec["full_action_spec", keys.ACTION] = Categorical(
            n=self.n_actions, shape=env_spec.shape[:-1], dtype=torch.int64
        )
        return input_spec
