<?xml version="1.0" encoding="UTF-8"?>
<fmiModelDescription
  fmiVersion="2.0"
  modelName="torchrl_hvac_single_zone"
  guid="{007bf7df-728f-5e06-b56b-6cef09a7bd14}"
  description="torchrl-hvac's two-node-per-zone RC building, exact zero-order-hold steps"
  generationTool="torchrl-hvac 0.1.0"
  variableNamingConvention="structured"
  numberOfEventIndicators="0">
  <CoSimulation modelIdentifier="rc_building"
    canHandleVariableCommunicationStepSize="true"
    canBeInstantiatedOnlyOncePerProcess="false"
    canNotUseMemoryManagementFunctions="true">
    <SourceFiles>
      <File name="rc_building.c"/>
    </SourceFiles>
  </CoSimulation>
  <UnitDefinitions>
    <Unit name="1"><BaseUnit/></Unit>
    <Unit name="J/K"><BaseUnit kg="1" m="2" s="-2" K="-1"/></Unit>
    <Unit name="W"><BaseUnit kg="1" m="2" s="-3"/></Unit>
    <Unit name="W.s/kg"><BaseUnit m="2" s="-2"/></Unit>
    <Unit name="W/K"><BaseUnit kg="1" m="2" s="-3" K="-1"/></Unit>
    <Unit name="degC"><BaseUnit K="1" offset="273.15"/></Unit>
    <Unit name="kg/s"><BaseUnit kg="1" s="-1"/></Unit>
  </UnitDefinitions>
  <DefaultExperiment startTime="0" stopTime="86400" stepSize="60"/>
  <ModelVariables>
    <ScalarVariable name="T_out" valueReference="0" causality="input" variability="continuous" description="outdoor air temperature">
      <Real unit="degC" start="25.0"/>
    </ScalarVariable>
    <ScalarVariable name="T_supply" valueReference="1" causality="input" variability="continuous" description="fan-coil supply air temperature">
      <Real unit="degC" start="10.0"/>
    </ScalarVariable>
    <ScalarVariable name="cooling_cop" valueReference="2" causality="parameter" variability="fixed" description="chiller COP">
      <Real unit="1" start="3.0"/>
    </ScalarVariable>
    <ScalarVariable name="fan_power" valueReference="3" causality="parameter" variability="fixed" description="fan electric power per unit airflow">
      <Real unit="W.s/kg" start="500.0"/>
    </ScalarVariable>
    <ScalarVariable name="solar_to_air_fraction" valueReference="4" causality="parameter" variability="fixed" description="share of solar gains heating the air node">
      <Real unit="1" start="0.3"/>
    </ScalarVariable>
    <ScalarVariable name="internal_to_air_fraction" valueReference="5" causality="parameter" variability="fixed" description="convective share of internal gains">
      <Real unit="1" start="0.5"/>
    </ScalarVariable>
    <ScalarVariable name="P_electric" valueReference="6" causality="output" variability="continuous" initial="calculated" description="mean chiller and fan power over the step">
      <Real unit="W"/>
    </ScalarVariable>
    <ScalarVariable name="zone[1].C_air" valueReference="16" causality="parameter" variability="fixed" description="air and furnishings heat capacity">
      <Real unit="J/K" start="1809000.0"/>
    </ScalarVariable>
    <ScalarVariable name="zone[1].C_mass" valueReference="17" causality="parameter" variability="fixed" description="envelope and structure heat capacity">
      <Real unit="J/K" start="15000000.0"/>
    </ScalarVariable>
    <ScalarVariable name="zone[1].G_air_mass" valueReference="18" causality="parameter" variability="fixed" description="air to mass conductance">
      <Real unit="W/K" start="1000.0"/>
    </ScalarVariable>
    <ScalarVariable name="zone[1].G_envelope" valueReference="19" causality="parameter" variability="fixed" description="mass to outdoors conductance">
      <Real unit="W/K" start="78.0"/>
    </ScalarVariable>
    <ScalarVariable name="zone[1].G_window" valueReference="20" causality="parameter" variability="fixed" description="air to outdoors conductance (glazing, infiltration)">
      <Real unit="W/K" start="110.25"/>
    </ScalarVariable>
    <ScalarVariable name="zone[1].T_start_air" valueReference="21" causality="parameter" variability="fixed" description="air temperature at initialisation">
      <Real unit="degC" start="23.0"/>
    </ScalarVariable>
    <ScalarVariable name="zone[1].T_start_mass" valueReference="22" causality="parameter" variability="fixed" description="mass temperature at initialisation">
      <Real unit="degC" start="23.0"/>
    </ScalarVariable>
    <ScalarVariable name="zone[1].m_flow" valueReference="23" causality="input" variability="continuous" description="fan-coil airflow">
      <Real unit="kg/s" start="0.0"/>
    </ScalarVariable>
    <ScalarVariable name="zone[1].Q_solar" valueReference="24" causality="input" variability="continuous" description="solar gain through the windows">
      <Real unit="W" start="0.0"/>
    </ScalarVariable>
    <ScalarVariable name="zone[1].Q_internal" valueReference="25" causality="input" variability="continuous" description="internal gains (people, lights, equipment)">
      <Real unit="W" start="0.0"/>
    </ScalarVariable>
    <ScalarVariable name="zone[1].T_air" valueReference="26" causality="output" variability="continuous" initial="calculated" description="zone air temperature">
      <Real unit="degC"/>
    </ScalarVariable>
    <ScalarVariable name="zone[1].T_mass" valueReference="27" causality="output" variability="continuous" initial="calculated" description="envelope mass temperature">
      <Real unit="degC"/>
    </ScalarVariable>
    <ScalarVariable name="zone[1].Q_cooling" valueReference="28" causality="output" variability="continuous" initial="calculated" description="mean fan-coil cooling power over the step">
      <Real unit="W"/>
    </ScalarVariable>
  </ModelVariables>
  <ModelStructure>
    <Outputs>
      <Unknown index="7"/>
      <Unknown index="18"/>
      <Unknown index="19"/>
      <Unknown index="20"/>
    </Outputs>
    <InitialUnknowns>
      <Unknown index="7"/>
      <Unknown index="18"/>
      <Unknown index="19"/>
      <Unknown index="20"/>
    </InitialUnknowns>
  </ModelStructure>
</fmiModelDescription>
