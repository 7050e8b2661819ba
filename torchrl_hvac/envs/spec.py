"""Bring-your-own buildings: :class:`BuildingSpec`, a building the package can rebuild.

A preset is a name; a :class:`BuildingSpec` is the same for your own EnergyPlus model or FMU:
the model, the env class's own options (zones and actuation, or the FMU's variable mapping)
and a name for its files. :func:`~torchrl_hvac.envs.make_building`,
:func:`~torchrl_hvac.transforms.make_env`, :func:`~torchrl_hvac.evaluation.evaluate`,
:func:`~torchrl_hvac.trainers.pretrain.pretrain` and the CLI's ``--preset`` take one wherever
they take a preset name, because each of them builds the building again for its own period,
weather, seed and batch. On the command line a spec is a JSON file::

    {"name": "small_office", "backend": "energyplus", "model": "small_office",
     "options": {"zones": ["Core_ZN", "Perimeter_ZN_1"], "actuation": "setpoint",
                 "setpoints_c": [26.0, 22.0]}}

``model`` is a path (relative paths are read from the JSON file's folder) or, for EnergyPlus,
a name of ``pyenergyplus.dataset.ref_models``.
"""

from __future__ import annotations

import inspect
import json
import re
from collections.abc import Mapping
from dataclasses import dataclass, field
from pathlib import Path

from torchrl_hvac._io import write_json
from torchrl_hvac.envs.energyplus import EnergyPlusBuildingEnv
from torchrl_hvac.envs.fmu import FMUBuildingEnv
from torchrl_hvac.envs.presets import PRESETS, preset_parameters

#: The keywords every building env takes from :func:`~torchrl_hvac.envs.make_building`; a
#: spec's options hold the rest.
COMMON_KEYWORDS = ("weather", "tariff", "period", "config", "batch_size", "seed", "step_minutes")
#: The options a spec must give, per backend.
REQUIRED_OPTIONS = {
    "energyplus": ("zones",),
    "fmu": ("zone_temperatures", "airflow_inputs", "max_airflow_kg_per_s"),
}
_NAME = re.compile(r"[A-Za-z0-9][A-Za-z0-9_.-]*")


def _env_class(backend: str):
    return EnergyPlusBuildingEnv if backend == "energyplus" else FMUBuildingEnv


@dataclass(frozen=True)
class BuildingSpec:
    """Your own building, as :func:`~torchrl_hvac.envs.make_building` builds it.

    Keyword Args:
        name: names its files (``<name>_predictor.pt``, ``<name>.json``) and its reports;
            letters, digits, ``_``, ``.`` and ``-``, not a preset's name.
        backend: ``"energyplus"`` (:class:`~torchrl_hvac.envs.energyplus.EnergyPlusBuildingEnv`)
            or ``"fmu"`` (:class:`~torchrl_hvac.envs.fmu.FMUBuildingEnv`).
        model: the ``.idf`` / ``.epJSON`` or ``.fmu`` path; for EnergyPlus also a name of
            ``pyenergyplus.dataset.ref_models``.
        options: the env class's keywords other than :data:`COMMON_KEYWORDS` (EnergyPlus:
            ``zones``, ``actuation``, ``setpoints_c``, ...; FMU: ``zone_temperatures``,
            ``airflow_inputs``, ``max_airflow_kg_per_s``, ...). Defaults to ``{}``.

    Raises:
        ValueError: for a bad name or backend, a missing model, an option the env class does
            not take or a required one left out; the message names the value and what was
            expected.

    Examples:
        >>> from torchrl_hvac.envs import BuildingSpec
        >>> spec = BuildingSpec(
        ...     name="small_office", backend="energyplus", model="small_office",
        ...     options={"zones": ["Core_ZN"], "actuation": "setpoint",
        ...              "setpoints_c": [26.0, 22.0]})
        >>> spec.n_zones, spec.model_path.name
        (1, 'RefBldgSmallOfficeNew2004_Chicago.idf')
    """

    name: str
    backend: str
    model: str
    options: Mapping = field(default_factory=dict)

    def __post_init__(self):
        if not isinstance(self.name, str) or not _NAME.fullmatch(self.name):
            raise ValueError(
                f"a building's name must be letters, digits, '_', '.' or '-' (it names files), "
                f"got {self.name!r}"
            )
        if self.name in PRESETS:
            raise ValueError(f"{self.name!r} is a preset's name; give your building its own")
        if self.backend not in REQUIRED_OPTIONS:
            raise ValueError(
                f"a building spec's backend must be one of {tuple(REQUIRED_OPTIONS)}, got "
                f"{self.backend!r} (an RC building is RCBuildingEnv(RCParameters(...)))"
            )
        if not isinstance(self.options, Mapping):
            raise ValueError(f"options must be a mapping, got {type(self.options).__name__}")
        object.__setattr__(self, "model", str(self.model))
        object.__setattr__(self, "options", dict(self.options))
        accepted = [
            name
            for name, p in inspect.signature(_env_class(self.backend).__init__).parameters.items()
            if p.kind is inspect.Parameter.KEYWORD_ONLY and name not in COMMON_KEYWORDS
        ]
        unknown = sorted(set(self.options) - set(accepted))
        if unknown:
            raise ValueError(
                f"{self.backend} building {self.name!r}: unknown option(s) {unknown}; "
                f"expected some of {accepted}"
            )
        missing = [k for k in REQUIRED_OPTIONS[self.backend] if k not in self.options]
        if missing:
            raise ValueError(f"{self.backend} building {self.name!r} needs option(s) {missing}")
        _ = self.model_path  # a missing model fails here, not at the first reset

    @property
    def model_path(self) -> Path:
        """The model file (a ``ref_models`` name resolved)."""
        path = Path(self.model).expanduser()
        if path.is_file():
            return path
        if self.backend == "energyplus":
            from pyenergyplus.dataset import ref_models

            if self.model in ref_models:
                return Path(ref_models[self.model])
            raise ValueError(
                f"building {self.name!r}: model {self.model!r} is neither a file nor a name of "
                f"pyenergyplus.dataset.ref_models ({sorted(ref_models)[:6]} ...)"
            )
        raise ValueError(f"building {self.name!r}: no FMU file {self.model!r}")

    @property
    def n_zones(self) -> int:
        """The zones the env reads and controls."""
        key = "zones" if self.backend == "energyplus" else "zone_temperatures"
        return len(self.options[key])

    def build(self, **common):
        """The env, with :data:`COMMON_KEYWORDS` (period, weather, seed, ...) as given."""
        return _env_class(self.backend)(self.model_path, **self.options, **common)

    @classmethod
    def from_json(cls, path: str | Path) -> BuildingSpec:
        """Reads a spec written as JSON (relative model paths from the file's folder).

        Raises:
            ValueError: for a missing or malformed file, naming it and what is wrong.
        """
        path = Path(path)
        try:
            data = json.loads(path.read_text())
        except OSError as err:
            raise ValueError(f"cannot read building spec {str(path)!r}: {err.strerror}") from None
        except ValueError as err:
            raise ValueError(f"building spec {str(path)!r} is not JSON: {err}") from None
        fields = {"name", "backend", "model", "options"}
        if not isinstance(data, dict) or not {"name", "backend", "model"} <= set(data):
            raise ValueError(
                f"building spec {str(path)!r} must be a JSON object with 'name', 'backend', "
                f"'model' and optionally 'options'"
            )
        if set(data) - fields:
            raise ValueError(
                f"building spec {str(path)!r}: unknown field(s) {sorted(set(data) - fields)}; "
                f"expected {sorted(fields)}"
            )
        model = Path(str(data["model"])).expanduser()
        if not model.is_absolute() and (path.parent / model).is_file():
            data["model"] = str(path.parent / model)
        return cls(**data)

    def to_json(self, path: str | Path) -> Path:
        """Writes the spec (atomically) where :meth:`from_json` reads it."""
        record = {"name": self.name, "backend": self.backend, "model": self.model}
        return write_json(path, {**record, "options": self.options})


def resolve_building(building) -> str | BuildingSpec:
    """A preset name, a :class:`BuildingSpec`, or a ``.json`` path to one (as the CLI's
    ``--preset`` gives it), as a preset name or a spec.

    Raises:
        ValueError: for anything else, listing the presets.
    """
    if isinstance(building, BuildingSpec) or building in PRESETS:
        return building
    if isinstance(building, (str, Path)) and str(building).endswith(".json"):
        return BuildingSpec.from_json(building)
    raise ValueError(
        f"unknown building preset {building!r}: expected one of {list(PRESETS)}, a "
        "BuildingSpec or a building spec .json file"
    )


def building_name(building) -> str:
    """What names the building's files: the preset, or the spec's ``name``."""
    building = resolve_building(building)
    return building.name if isinstance(building, BuildingSpec) else building


def building_zones(building) -> int:
    """The building's number of zones, without building it."""
    building = resolve_building(building)
    if isinstance(building, BuildingSpec):
        return building.n_zones
    return preset_parameters(building).n_zones
