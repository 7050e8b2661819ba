"""Intersphinx inventories for the libraries the API pages link to, built without a network.

The docs build offline (only package indexes are reachable from the build machines), so
intersphinx cannot download ``objects.inv``. Python's inventory is Debian's (``python3.11-doc``,
copied to ``docs/_inventories/python.inv``); for torch, tensordict, torchrl, numpy and gymnasium
this module writes a small inventory of the names the docs refer to, each pointing at its page
in that library's published documentation (their ``stable`` pages).
Every name is also entered under the module that defines it (``torchrl.envs.transforms._base
.Transform``), which is how type hints spell it, so both spellings link to the public page.
"""

import importlib
import zlib
from pathlib import Path

# project -> (documentation root, page of a name, names the docs refer to)
LIBRARIES = {
    "torch": (
        "https://docs.pytorch.org/docs/stable/",
        {
            "torch.Tensor": "tensors.html#torch.Tensor",
            "torch.Size": "size.html#torch.Size",
            "torch.device": "tensor_attributes.html#torch.device",
            "torch.dtype": "tensor_attributes.html#torch.dtype",
            "torch.Generator": "generated/torch.Generator.html",
            "torch.nn.Module": "generated/torch.nn.Module.html",
            "torch.nn.Linear": "generated/torch.nn.Linear.html",
            "torch.optim.Optimizer": "optim.html#torch.optim.Optimizer",
        },
    ),
    "tensordict": (
        "https://docs.pytorch.org/tensordict/stable/",
        {
            name: f"reference/generated/{name}.html"
            for name in [
                "tensordict.TensorDict",
                "tensordict.TensorDictBase",
                "tensordict.nn.TensorDictModule",
                "tensordict.nn.TensorDictModuleBase",
                "tensordict.nn.TensorDictSequential",
            ]
        },
    ),
    "torchrl": (
        "https://docs.pytorch.org/rl/stable/",
        {
            name: f"reference/generated/{name}.html"
            for name in [
                "torchrl.envs.EnvBase",
                "torchrl.envs.ParallelEnv",
                "torchrl.envs.SerialEnv",
                "torchrl.envs.transforms.Transform",
                "torchrl.envs.transforms.TransformedEnv",
                "torchrl.envs.transforms.Compose",
                "torchrl.envs.transforms.RewardScaling",
                "torchrl.envs.transforms.CatFrames",
                "torchrl.envs.transforms.StepCounter",
                "torchrl.data.TensorSpec",
                "torchrl.data.Composite",
                "torchrl.data.Bounded",
                "torchrl.data.Unbounded",
                "torchrl.data.Categorical",
                "torchrl.data.Binary",
                "torchrl.data.ReplayBuffer",
                "torchrl.data.TensorDictPrioritizedReplayBuffer",
                "torchrl.data.LazyTensorStorage",
                "torchrl.data.postprocs.MultiStep",
                "torchrl.modules.QValueActor",
                "torchrl.modules.EGreedyModule",
                "torchrl.objectives.DQNLoss",
                "torchrl.objectives.SoftUpdate",
                "torchrl.objectives.HardUpdate",
                "torchrl.collectors.Collector",
                "torchrl.collectors.MultiSyncCollector",
                "torchrl.collectors.distributed.RayCollector",
                "torchrl.trainers.algorithms.DQNTrainer",
                "torchrl.record.loggers.csv.CSVLogger",
                "torchrl.record.loggers.tensorboard.TensorboardLogger",
            ]
        },
    ),
    "numpy": (
        "https://numpy.org/doc/stable/",
        {"numpy.ndarray": "reference/generated/numpy.ndarray.html"},
    ),
    "gymnasium": (
        "https://gymnasium.farama.org/",
        {
            "gymnasium.Env": "api/env/#gymnasium.Env",
            "gymnasium.spaces.Space": "api/spaces/#gymnasium.spaces.Space",
        },
    ),
}


_ABBREVIATIONS = {"np.": "numpy.", "nn.": "torch.nn."}


def public_name(short: str) -> str | None:
    """The inventory name that ``short`` (an abbreviation such as ``np.ndarray``, or a bare
    class name such as ``TensorDictBase``) stands for, where exactly one matches."""
    for prefix, full in _ABBREVIATIONS.items():
        if short.startswith(prefix):
            return full + short[len(prefix):]
    matches = [n for _, pages in LIBRARIES.values() for n in pages if n.rpartition(".")[2] == short]
    return matches[0] if len(matches) == 1 else None


def _defining_name(public: str) -> str | None:
    module, _, name = public.rpartition(".")
    try:
        obj = getattr(importlib.import_module(module), name)
    except (ImportError, AttributeError):
        return None
    defined = f"{getattr(obj, '__module__', '')}.{getattr(obj, '__qualname__', '')}"
    return defined if defined != public and not defined.startswith(".") else None


def _write_inventory(path: Path, project: str, pages: dict[str, str]) -> None:
    lines = []
    for public, page in sorted(pages.items()):
        # name, domain:role, priority, page, display name ("-": the name itself)
        lines.append(f"{public} py:class 1 {page} -")
        defined = _defining_name(public)
        if defined:
            lines.append(f"{defined} py:class 1 {page} {public}")
    header = (
        "# Sphinx inventory version 2\n"
        f"# Project: {project}\n"
        "# Version: \n"
        "# The remainder of this file is compressed using zlib.\n"
    )
    data = header.encode() + zlib.compress(("\n".join(lines) + "\n").encode())
    if not path.is_file() or path.read_bytes() != data:
        path.write_bytes(data)


def mapping(python: Path, folder: Path) -> dict[str, tuple[str, str]]:
    """Writes the generated inventories under ``folder`` and returns ``intersphinx_mapping``
    (``python``: Python's own inventory file)."""
    folder.mkdir(parents=True, exist_ok=True)
    result = {"python": ("https://docs.python.org/3.11/", str(python))}
    for project, (root, pages) in LIBRARIES.items():
        path = folder / f"{project}.inv"
        _write_inventory(path, project, pages)
        result[project] = (root, str(path))
    return result
