"""Our RC building as an FMI 2.0 co-simulation FMU, written from the Python parameters.

The C model (``assets/rc_fmu/sources/rc_building.c``) is generic: the number of zones, the air
heat capacity and every parameter's default come from ``model_config.h``, and the variables
from ``modelDescription.xml``, which :func:`write_source_fmu` writes from an
:class:`~torchrl_hvac.envs.rc.RCParameters`, so the FMU and :class:`RCBuildingEnv` cannot drift
apart. The source FMUs of the presets are committed in ``assets/rc_fmu/<preset>/`` (a test
checks that they are what this module writes); :func:`build_rc_fmu` compiles one with fmpy's
build support (cmake and the C compiler) and caches the binary FMU by content hash.

Variables (value references in the C file's layout):

=====================================  =========  ===============================
name                                   causality  meaning
=====================================  =========  ===============================
``T_out``                              input      outdoor temperature, °C
``T_supply``                           input      supply air temperature, °C
``zone[i].m_flow``                     input      fan-coil airflow, kg/s
``zone[i].Q_solar``                    input      solar gain through windows, W
``zone[i].Q_internal``                 input      internal gains, W
``zone[i].T_air``, ``zone[i].T_mass``  output     node temperatures, °C
``zone[i].Q_cooling``                  output     mean cooling power over the step, W
``P_electric``                         output     mean chiller + fan power over the step, W
``zone[i].C_air`` … ``G_partition``    parameter  the RC network (J/K, W/K)
``zone[i].T_start_air``/``_mass``      parameter  node temperatures at initialisation
=====================================  =========  ===============================
"""

from __future__ import annotations

import hashlib
import os
import shutil
import tempfile
import uuid
import zipfile
from dataclasses import dataclass
from pathlib import Path
from xml.sax.saxutils import quoteattr

import torchrl_hvac
from torchrl_hvac._io import atomic_write
from torchrl_hvac.envs.presets import PRESETS, preset_parameters
from torchrl_hvac.envs.rc import AIR_HEAT_CAPACITY_J_PER_KG_K, RCParameters

MODEL_IDENTIFIER = "rc_building"
SOURCES = Path(__file__).parent / "assets" / "rc_fmu" / "sources"
ASSETS = Path(__file__).parent / "assets" / "rc_fmu"
C_SOURCE = SOURCES / "rc_building.c"
# The C file's value-reference layout.
ZONE_BASE, ZONE_STRIDE = 16, 16
ZONE_FIELDS = {
    "C_air": 0,
    "C_mass": 1,
    "G_air_mass": 2,
    "G_envelope": 3,
    "G_window": 4,
    "T_start_air": 5,
    "T_start_mass": 6,
    "m_flow": 7,
    "Q_solar": 8,
    "Q_internal": 9,
    "T_air": 10,
    "T_mass": 11,
    "Q_cooling": 12,
}
DEFAULT_START_TEMPERATURE_C = 23.0


@dataclass(frozen=True)
class Variable:
    """One scalar variable of the model description."""

    name: str
    value_reference: int
    causality: str
    unit: str
    description: str
    start: float | None = None

    @property
    def variability(self) -> str:
        return "fixed" if self.causality == "parameter" else "continuous"


def zone_vr(zone: int, field: str) -> int:
    """Value reference of ``zone[zone + 1].<field>``."""
    return ZONE_BASE + ZONE_STRIDE * zone + ZONE_FIELDS[field]


def adjacency_vr(n_zones: int, i: int, j: int) -> int:
    """Value reference of ``G_partition[i + 1,j + 1]`` (``i < j``)."""
    return ZONE_BASE + ZONE_STRIDE * n_zones + n_zones * i + j


def variables(parameters: RCParameters) -> list[Variable]:
    """Every variable of the FMU of ``parameters``, in model-description order."""
    n = parameters.n_zones
    out = [
        Variable("T_out", 0, "input", "degC", "outdoor air temperature", 25.0),
        Variable("T_supply", 1, "input", "degC", "fan-coil supply air temperature", 10.0),
        Variable("cooling_cop", 2, "parameter", "1", "chiller COP", parameters.cooling_cop),
        Variable(
            "fan_power",
            3,
            "parameter",
            "W.s/kg",
            "fan electric power per unit airflow",
            parameters.fan_power_w_per_kg_per_s,
        ),
        Variable(
            "solar_to_air_fraction",
            4,
            "parameter",
            "1",
            "share of solar gains heating the air node",
            parameters.solar_to_air_fraction,
        ),
        Variable(
            "internal_to_air_fraction",
            5,
            "parameter",
            "1",
            "convective share of internal gains",
            parameters.internal_to_air_fraction,
        ),
        Variable("P_electric", 6, "output", "W", "mean chiller and fan power over the step"),
    ]
    for i, zone in enumerate(parameters.zones):
        values = {
            "C_air": (
                "parameter",
                "J/K",
                "air and furnishings heat capacity",
                zone.air_capacitance_j_per_k,
            ),
            "C_mass": (
                "parameter",
                "J/K",
                "envelope and structure heat capacity",
                zone.mass_capacitance_j_per_k,
            ),
            "G_air_mass": (
                "parameter",
                "W/K",
                "air to mass conductance",
                zone.air_mass_conductance_w_per_k,
            ),
            "G_envelope": (
                "parameter",
                "W/K",
                "mass to outdoors conductance",
                zone.envelope_conductance_w_per_k,
            ),
            "G_window": (
                "parameter",
                "W/K",
                "air to outdoors conductance (glazing, infiltration)",
                zone.window_conductance_w_per_k,
            ),
            "T_start_air": (
                "parameter",
                "degC",
                "air temperature at initialisation",
                DEFAULT_START_TEMPERATURE_C,
            ),
            "T_start_mass": (
                "parameter",
                "degC",
                "mass temperature at initialisation",
                DEFAULT_START_TEMPERATURE_C,
            ),
            "m_flow": ("input", "kg/s", "fan-coil airflow", 0.0),
            "Q_solar": ("input", "W", "solar gain through the windows", 0.0),
            "Q_internal": ("input", "W", "internal gains (people, lights, equipment)", 0.0),
            "T_air": ("output", "degC", "zone air temperature", None),
            "T_mass": ("output", "degC", "envelope mass temperature", None),
            "Q_cooling": ("output", "W", "mean fan-coil cooling power over the step", None),
        }
        for field, (causality, unit, description, start) in values.items():
            out.append(
                Variable(
                    f"zone[{i + 1}].{field}", zone_vr(i, field), causality, unit, description, start
                )
            )
    conductance = {(min(i, j), max(i, j)): 0.0 for i in range(n) for j in range(n) if i != j}
    for i, j, g in parameters.adjacency:
        conductance[min(i, j), max(i, j)] += g
    for (i, j), g in sorted(conductance.items()):
        out.append(
            Variable(
                f"G_partition[{i + 1},{j + 1}]",
                adjacency_vr(n, i, j),
                "parameter",
                "W/K",
                f"air to air conductance between zones {i + 1} and {j + 1}",
                g,
            )
        )
    return out


UNITS = {
    "degC": '<BaseUnit K="1" offset="273.15"/>',
    "K": '<BaseUnit K="1"/>',
    "W": '<BaseUnit kg="1" m="2" s="-3"/>',
    "W/K": '<BaseUnit kg="1" m="2" s="-3" K="-1"/>',
    "J/K": '<BaseUnit kg="1" m="2" s="-2" K="-1"/>',
    "kg/s": '<BaseUnit kg="1" s="-1"/>',
    "W.s/kg": '<BaseUnit m="2" s="-2"/>',
    "1": "<BaseUnit/>",
}


def _model_description(parameters: RCParameters, name: str, guid: str) -> str:
    variables_ = variables(parameters)
    used = sorted({v.unit for v in variables_})
    lines = [
        '<?xml version="1.0" encoding="UTF-8"?>',
        "<fmiModelDescription",
        '  fmiVersion="2.0"',
        f"  modelName={quoteattr(name)}",
        f'  guid="{guid}"',
        "  description=\"torchrl-hvac's two-node-per-zone RC building, exact zero-order-hold "
        'steps"',
        f'  generationTool="torchrl-hvac {torchrl_hvac.__version__}"',
        '  variableNamingConvention="structured"',
        '  numberOfEventIndicators="0">',
        f'  <CoSimulation modelIdentifier="{MODEL_IDENTIFIER}"',
        '    canHandleVariableCommunicationStepSize="true"',
        '    canBeInstantiatedOnlyOncePerProcess="false"',
        '    canNotUseMemoryManagementFunctions="true">',
        "    <SourceFiles>",
        f'      <File name="{C_SOURCE.name}"/>',
        "    </SourceFiles>",
        "  </CoSimulation>",
        "  <UnitDefinitions>",
    ]
    for unit in used:
        lines.append(f'    <Unit name="{unit}">{UNITS[unit]}</Unit>')
    lines += [
        "  </UnitDefinitions>",
        '  <DefaultExperiment startTime="0" stopTime="86400" stepSize="60"/>',
        "  <ModelVariables>",
    ]
    outputs = []
    for index, v in enumerate(variables_, start=1):
        start = "" if v.start is None else f' start="{v.start!r}"'
        initial = ' initial="calculated"' if v.causality == "output" else ""
        lines += [
            f'    <ScalarVariable name="{v.name}" valueReference="{v.value_reference}" '
            f'causality="{v.causality}" variability="{v.variability}"{initial} '
            f"description={quoteattr(v.description)}>",
            f'      <Real unit="{v.unit}"{start}/>',
            "    </ScalarVariable>",
        ]
        if v.causality == "output":
            outputs.append(index)
    lines += ["  </ModelVariables>", "  <ModelStructure>", "    <Outputs>"]
    lines += [f'      <Unknown index="{i}"/>' for i in outputs]
    lines += ["    </Outputs>", "    <InitialUnknowns>"]
    lines += [f'      <Unknown index="{i}"/>' for i in outputs]
    lines += ["    </InitialUnknowns>", "  </ModelStructure>", "</fmiModelDescription>", ""]
    return "\n".join(lines)


def _config_header(parameters: RCParameters, guid: str) -> str:
    variables_ = variables(parameters)
    size = ZONE_BASE + ZONE_STRIDE * parameters.n_zones + parameters.n_zones**2
    defaults = [0.0] * size
    for v in variables_:
        if v.start is not None:
            defaults[v.value_reference] = v.start
    values = ",\n    ".join(repr(float(d)) for d in defaults)
    return "\n".join(
        [
            "/* Generated by torchrl_hvac.envs.fmu_export from the Python parameters. */",
            "#ifndef RC_MODEL_CONFIG_H",
            "#define RC_MODEL_CONFIG_H",
            f"#define N_ZONES {parameters.n_zones}",
            f"#define AIR_HEAT_CAPACITY_J_PER_KG_K {AIR_HEAT_CAPACITY_J_PER_KG_K!r}",
            f'#define RC_GUID "{guid}"',
            f"static const double rc_default_start[{size}] = {{",
            f"    {values}",
            "};",
            "#endif",
            "",
        ]
    )


def source_files(parameters: RCParameters, name: str) -> dict[str, str]:
    """``{relative path: text}`` of the source FMU of ``parameters``.

    The GUID is derived from everything else, so the same parameters always give the same
    files and any change to them gives a new GUID.
    """
    c_source = C_SOURCE.read_text()
    probe = _model_description(parameters, name, "") + _config_header(parameters, "") + c_source
    guid = "{" + str(uuid.uuid5(uuid.NAMESPACE_URL, hashlib.sha256(probe.encode()).hexdigest()))
    guid += "}"
    return {
        "modelDescription.xml": _model_description(parameters, name, guid),
        "sources/model_config.h": _config_header(parameters, guid),
        f"sources/{C_SOURCE.name}": c_source,
    }


def write_source_fmu(parameters: RCParameters, folder: str | Path, name: str) -> Path:
    """Writes the source FMU (``modelDescription.xml`` and ``sources/``) into ``folder``."""
    folder = Path(folder)
    for relative, text in source_files(parameters, name).items():
        path = folder / relative
        path.parent.mkdir(parents=True, exist_ok=True)
        path.write_text(text)
    return folder


def cache_dir() -> Path:
    """Where built FMUs are kept: ``$TORCHRL_HVAC_CACHE/fmu`` or ``~/.cache/torchrl_hvac/fmu``."""
    root = os.environ.get("TORCHRL_HVAC_CACHE")
    base = Path(root) if root else Path.home() / ".cache" / "torchrl_hvac"
    return base / "fmu"


def build_rc_fmu(
    parameters: RCParameters, name: str = "rc_building", *, cache: str | Path | None = None
) -> Path:
    """The binary FMU of ``parameters``, built on first use and cached by content hash.

    Args:
        parameters: the building.
        name: the model name written into the model description. Defaults to
            ``"rc_building"``.

    Keyword Args:
        cache: folder of built FMUs. Defaults to :func:`cache_dir` ``()``.

    Raises:
        RuntimeError: when cmake or the C compiler is missing or the build fails; the message
            carries the build's output.
    """
    import fmpy

    files = source_files(parameters, name)
    digest = hashlib.sha256(
        "".join(f"{k}\n{v}" for k, v in sorted(files.items())).encode() + fmpy.platform.encode()
    ).hexdigest()[:16]
    target = Path(cache) if cache is not None else cache_dir()
    path = target / f"{name}-{digest}.fmu"
    if path.is_file():
        return path
    if shutil.which("cmake") is None:
        raise RuntimeError(
            "building the RC FMU needs cmake and a C compiler: install them (e.g. "
            "`apt install cmake gcc`) or pass a prebuilt FMU to FMUBuildingEnv"
        )
    with tempfile.TemporaryDirectory() as scratch:
        unpacked = Path(scratch) / "fmu"
        for relative, text in files.items():
            file = unpacked / relative
            file.parent.mkdir(parents=True, exist_ok=True)
            file.write_text(text)
        _compile(unpacked, Path(scratch) / "build")

        def archive(tmp: str) -> None:
            with zipfile.ZipFile(tmp, "w", zipfile.ZIP_DEFLATED) as zf:
                for file in sorted(unpacked.rglob("*")):
                    if file.is_file():
                        zf.write(file, file.relative_to(unpacked).as_posix())

        return atomic_write(path, archive)


def _compile(unpacked: Path, build: Path) -> None:
    """cmake with fmpy's settings and CMakeLists: the shared library into ``binaries/``."""
    import subprocess

    import fmpy.build

    build.mkdir()
    fmpy.build.create_cmake_settings(unpacked, build)
    source = Path(fmpy.build.__file__).parent / "c-code"
    for command in (
        ["cmake", "-S", str(source), "-B", str(build)],
        ["cmake", "--build", str(build), "--target", "install", "--config", "Release"],
    ):
        result = subprocess.run(command, capture_output=True, text=True)
        if result.returncode != 0:
            output = (result.stdout + result.stderr)[-3000:]
            raise RuntimeError(f"building the RC FMU failed: {' '.join(command)}\n{output}")


def export_presets(folder: str | Path = ASSETS) -> list[Path]:
    """Writes the source FMU of every preset into ``folder/<preset>/`` (what is committed)."""
    written = []
    for preset in PRESETS:
        target = Path(folder) / preset
        files = source_files(preset_parameters(preset), f"torchrl_hvac_{preset}")
        for relative, text in files.items():
            if relative.startswith("sources/rc_building"):
                continue  # one shared copy of the C model in assets/rc_fmu/sources
            path = target / relative
            path.parent.mkdir(parents=True, exist_ok=True)
            path.write_text(text)
            written.append(path)
    return written


if __name__ == "__main__":
    for written_path in export_presets():
        print(written_path)
