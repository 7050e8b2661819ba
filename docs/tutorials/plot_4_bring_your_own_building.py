"""
Bring your own building
=======================

Two ways to put your own building behind the env contract: an EnergyPlus model with real HVAC
(here the DOE small office reference building shipped with ``pyenergyplus``), controlled
through its thermostat setpoints, and a co-simulation FMU (here our own RC building exported
as an FMU, mapped by hand the way a third-party FMU would be).
"""

# %%
# An EnergyPlus reference building, thermostat actuation
# ------------------------------------------------------
# Level 0 sets the cooling setpoint to 26 °C, level 1 to 22 °C. Every zone named is read and
# controlled; a wrong name is an error that lists the model's zones.
import matplotlib.pyplot as plt
import torch
from pyenergyplus.dataset import ref_models

from torchrl_hvac import keys
from torchrl_hvac.envs import Period
from torchrl_hvac.envs.energyplus import EnergyPlusBuildingEnv
from torchrl_hvac.envs.fmu import FMUBuildingEnv
from torchrl_hvac.envs.fmu_export import build_rc_fmu
from torchrl_hvac.envs.presets import preset_parameters
from torchrl_hvac.modules import OnOffController

day = Period("08-02", 1)  # a Monday
office_zones = ["Core_ZN", "Perimeter_ZN_1", "Perimeter_ZN_3"]
office = EnergyPlusBuildingEnv(
    ref_models["small_office"],
    zones=office_zones,
    actuation="setpoint",
    setpoints_c=[26.0, 22.0],
    period=day,
    seed=0,
)
td = office.reset()
rows = []
for step in range(day.minutes // office.step_minutes):  # one step = 15 simulated minutes
    level = 1 if 8 * 4 <= step < 18 * 4 else 0   # cool harder in office hours
    action = torch.full(office.action_spec.shape, level, dtype=torch.int64)
    td = office.step(td.set("action", action))["next"]
    rows.append(td["minutes"].select(keys.TRUE_TEMPERATURE, keys.POWER))  # its 15 minutes
office.close()
office_day = torch.cat(rows)  # one row per minute
print(office_day[-1])

# %%
# A co-simulation FMU
# -------------------
# ``FMUBuildingEnv`` takes the names of the FMU's variables: which outputs are the zone
# temperatures, which inputs take the airflow and the supply temperature, which inputs take
# the weather, which outputs give the HVAC power. Here the FMU is our RC building, built from
# its C sources on first use.
parameters = preset_parameters("single_zone")
fmu = FMUBuildingEnv(
    build_rc_fmu(parameters, "torchrl_hvac_single_zone"),
    zone_temperatures=["zone[1].T_air"],
    airflow_inputs=["zone[1].m_flow"],
    max_airflow_kg_per_s=[parameters.zones[0].max_airflow_kg_per_s],
    supply_temperature_input="T_supply",
    weather_inputs={"T_out": "outdoor_temperature"},
    power_outputs=["P_electric"],
    period=day,
    seed=0,
    step_minutes=1,  # the ON-OFF thermostat switches any minute
)
fmu_day = fmu.rollout(day.minutes, OnOffController(1))
fmu.close()

# %%
hours = torch.arange(day.minutes) / 60
fig, axes = plt.subplots(1, 2, figsize=(10, 3.5), sharey=True)
for zone in range(office_day[keys.TRUE_TEMPERATURE].shape[-1]):
    axes[0].plot(hours, office_day[keys.TRUE_TEMPERATURE][:, zone], lw=1,
                 label=office_zones[zone])
axes[0].set(title="EnergyPlus small office, setpoint actuation", xlabel="hour",
            ylabel="zone air (°C)")
axes[0].legend(fontsize=7, ncol=2)
axes[1].plot(hours, fmu_day["next", *keys.TRUE_TEMPERATURE][:, 0], lw=1, label="zone 1")
axes[1].set(title="RC building as an FMU, ON-OFF", xlabel="hour")
axes[1].legend(fontsize=7)
fig.tight_layout()
