<?xml version="1.0" encoding="UTF-8"?>
<fmiModelDescription
  fmiVersion="2.0"
  modelName="torchrl_hvac_four_zone"
  guid="{b06bd270-16b0-51e8-a2db-c01c288c4822}"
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
      <Real unit="J/K" start="452250.0"/>
    </ScalarVariable>
    <ScalarVariable name="zone[1].C_mass" valueReference="17" causality="parameter" variability="fixed" description="envelope and structure heat capacity">
      <Real unit="J/K" start="3750000.0"/>
    </ScalarVariable>
    <ScalarVariable name="zone[1].G_air_mass" valueReference="18" causality="parameter" variability="fixed" description="air to mass conductance">
      <Real unit="W/K" start="250.0"/>
    </ScalarVariable>
    <ScalarVariable name="zone[1].G_envelope" valueReference="19" causality="parameter" variability="fixed" description="mass to outdoors conductance">
      <Real unit="W/K" start="19.5"/>
    </ScalarVariable>
    <ScalarVariable name="zone[1].G_window" valueReference="20" causality="parameter" variability="fixed" description="air to outdoors conductance (glazing, infiltration)">
      <Real unit="W/K" start="27.5625"/>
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
    <ScalarVariable name="zone[2].C_air" valueReference="32" causality="parameter" variability="fixed" description="air and furnishings heat capacity">
      <Real unit="J/K" start="452250.0"/>
    </ScalarVariable>
    <ScalarVariable name="zone[2].C_mass" valueReference="33" causality="parameter" variability="fixed" description="envelope and structure heat capacity">
      <Real unit="J/K" start="3750000.0"/>
    </ScalarVariable>
    <ScalarVariable name="zone[2].G_air_mass" valueReference="34" causality="parameter" variability="fixed" description="air to mass conductance">
      <Real unit="W/K" start="250.0"/>
    </ScalarVariable>
    <ScalarVariable name="zone[2].G_envelope" valueReference="35" causality="parameter" variability="fixed" description="mass to outdoors conductance">
      <Real unit="W/K" start="19.5"/>
    </ScalarVariable>
    <ScalarVariable name="zone[2].G_window" valueReference="36" causality="parameter" variability="fixed" description="air to outdoors conductance (glazing, infiltration)">
      <Real unit="W/K" start="27.5625"/>
    </ScalarVariable>
    <ScalarVariable name="zone[2].T_start_air" valueReference="37" causality="parameter" variability="fixed" description="air temperature at initialisation">
      <Real unit="degC" start="23.0"/>
    </ScalarVariable>
    <ScalarVariable name="zone[2].T_start_mass" valueReference="38" causality="parameter" variability="fixed" description="mass temperature at initialisation">
      <Real unit="degC" start="23.0"/>
    </ScalarVariable>
    <ScalarVariable name="zone[2].m_flow" valueReference="39" causality="input" variability="continuous" description="fan-coil airflow">
      <Real unit="kg/s" start="0.0"/>
    </ScalarVariable>
    <ScalarVariable name="zone[2].Q_solar" valueReference="40" causality="input" variability="continuous" description="solar gain through the windows">
      <Real unit="W" start="0.0"/>
    </ScalarVariable>
    <ScalarVariable name="zone[2].Q_internal" valueReference="41" causality="input" variability="continuous" description="internal gains (people, lights, equipment)">
      <Real unit="W" start="0.0"/>
    </ScalarVariable>
    <ScalarVariable name="zone[2].T_air" valueReference="42" causality="output" variability="continuous" initial="calculated" description="zone air temperature">
      <Real unit="degC"/>
    </ScalarVariable>
    <ScalarVariable name="zone[2].T_mass" valueReference="43" causality="output" variability="continuous" initial="calculated" description="envelope mass temperature">
      <Real unit="degC"/>
    </ScalarVariable>
    <ScalarVariable name="zone[2].Q_cooling" valueReference="44" causality="output" variability="continuous" initial="calculated" description="mean fan-coil cooling power over the step">
      <Real unit="W"/>
    </ScalarVariable>
    <ScalarVariable name="zone[3].C_air" valueReference="48" causality="parameter" variability="fixed" description="air and furnishings heat capacity">
      <Real unit="J/K" start="452250.0"/>
    </ScalarVariable>
    <ScalarVariable name="zone[3].C_mass" valueReference="49" causality="parameter" variability="fixed" description="envelope and structure heat capacity">
      <Real unit="J/K" start="3750000.0"/>
    </ScalarVariable>
    <ScalarVariable name="zone[3].G_air_mass" valueReference="50" causality="parameter" variability="fixed" description="air to mass conductance">
      <Real unit="W/K" start="250.0"/>
    </ScalarVariable>
    <ScalarVariable name="zone[3].G_envelope" valueReference="51" causality="parameter" variability="fixed" description="mass to outdoors conductance">
      <Real unit="W/K" start="19.5"/>
    </ScalarVariable>
    <ScalarVariable name="zone[3].G_window" valueReference="52" causality="parameter" variability="fixed" description="air to outdoors conductance (glazing, infiltration)">
      <Real unit="W/K" start="27.5625"/>
    </ScalarVariable>
    <ScalarVariable name="zone[3].T_start_air" valueReference="53" causality="parameter" variability="fixed" description="air temperature at initialisation">
      <Real unit="degC" start="23.0"/>
    </ScalarVariable>
    <ScalarVariable name="zone[3].T_start_mass" valueReference="54" causality="parameter" variability="fixed" description="mass temperature at initialisation">
      <Real unit="degC" start="23.0"/>
    </ScalarVariable>
    <ScalarVariable name="zone[3].m_flow" valueReference="55" causality="input" variability="continuous" description="fan-coil airflow">
      <Real unit="kg/s" start="0.0"/>
    </ScalarVariable>
    <ScalarVariable name="zone[3].Q_solar" valueReference="56" causality="input" variability="continuous" description="solar gain through the windows">
      <Real unit="W" start="0.0"/>
    </ScalarVariable>
    <ScalarVariable name="zone[3].Q_internal" valueReference="57" causality="input" variability="continuous" description="internal gains (people, lights, equipment)">
      <Real unit="W" start="0.0"/>
    </ScalarVariable>
    <ScalarVariable name="zone[3].T_air" valueReference="58" causality="output" variability="continuous" initial="calculated" description="zone air temperature">
      <Real unit="degC"/>
    </ScalarVariable>
    <ScalarVariable name="zone[3].T_mass" valueReference="59" causality="output" variability="continuous" initial="calculated" description="envelope mass temperature">
      <Real unit="degC"/>
    </ScalarVariable>
    <ScalarVariable name="zone[3].Q_cooling" valueReference="60" causality="output" variability="continuous" initial="calculated" description="mean fan-coil cooling power over the step">
      <Real unit="W"/>
    </ScalarVariable>
    <ScalarVariable name="zone[4].C_air" valueReference="64" causality="parameter" variability="fixed" description="air and furnishings heat capacity">
      <Real unit="J/K" start="452250.0"/>
    </ScalarVariable>
    <ScalarVariable name="zone[4].C_mass" valueReference="65" causality="parameter" variability="fixed" description="envelope and structure heat capacity">
      <Real unit="J/K" start="3750000.0"/>
    </ScalarVariable>
    <ScalarVariable name="zone[4].G_air_mass" valueReference="66" causality="parameter" variability="fixed" description="air to mass conductance">
      <Real unit="W/K" start="250.0"/>
    </ScalarVariable>
    <ScalarVariable name="zone[4].G_envelope" valueReference="67" causality="parameter" variability="fixed" description="mass to outdoors conductance">
      <Real unit="W/K" start="19.5"/>
    </ScalarVariable>
    <ScalarVariable name="zone[4].G_window" valueReference="68" causality="parameter" variability="fixed" description="air to outdoors conductance (glazing, infiltration)">
      <Real unit="W/K" start="27.5625"/>
    </ScalarVariable>
    <ScalarVariable name="zone[4].T_start_air" valueReference="69" causality="parameter" variability="fixed" description="air temperature at initialisation">
      <Real unit="degC" start="23.0"/>
    </ScalarVariable>
    <ScalarVariable name="zone[4].T_start_mass" valueReference="70" causality="parameter" variability="fixed" description="mass temperature at initialisation">
      <Real unit="degC" start="23.0"/>
    </ScalarVariable>
    <ScalarVariable name="zone[4].m_flow" valueReference="71" causality="input" variability="continuous" description="fan-coil airflow">
      <Real unit="kg/s" start="0.0"/>
    </ScalarVariable>
    <ScalarVariable name="zone[4].Q_solar" valueReference="72" causality="input" variability="continuous" description="solar gain through the windows">
      <Real unit="W" start="0.0"/>
    </ScalarVariable>
    <ScalarVariable name="zone[4].Q_internal" valueReference="73" causality="input" variability="continuous" description="internal gains (people, lights, equipment)">
      <Real unit="W" start="0.0"/>
    </ScalarVariable>
    <ScalarVariable name="zone[4].T_air" valueReference="74" causality="output" variability="continuous" initial="calculated" description="zone air temperature">
      <Real unit="degC"/>
    </ScalarVariable>
    <ScalarVariable name="zone[4].T_mass" valueReference="75" causality="output" variability="continuous" initial="calculated" description="envelope mass temperature">
      <Real unit="degC"/>
    </ScalarVariable>
    <ScalarVariable name="zone[4].Q_cooling" valueReference="76" causality="output" variability="continuous" initial="calculated" description="mean fan-coil cooling power over the step">
      <Real unit="W"/>
    </ScalarVariable>
    <ScalarVariable name="G_partition[1,2]" valueReference="81" causality="parameter" variability="fixed" description="air to air conductance between zones 1 and 2">
      <Real unit="W/K" start="37.5"/>
    </ScalarVariable>
    <ScalarVariable name="G_partition[1,3]" valueReference="82" causality="parameter" variability="fixed" description="air to air conductance between zones 1 and 3">
      <Real unit="W/K" start="0.0"/>
    </ScalarVariable>
    <ScalarVariable name="G_partition[1,4]" valueReference="83" causality="parameter" variability="fixed" description="air to air conductance between zones 1 and 4">
      <Real unit="W/K" start="37.5"/>
    </ScalarVariable>
    <ScalarVariable name="G_partition[2,3]" valueReference="86" causality="parameter" variability="fixed" description="air to air conductance between zones 2 and 3">
      <Real unit="W/K" start="37.5"/>
    </ScalarVariable>
    <ScalarVariable name="G_partition[2,4]" valueReference="87" causality="parameter" variability="fixed" description="air to air conductance between zones 2 and 4">
      <Real unit="W/K" start="0.0"/>
    </ScalarVariable>
    <ScalarVariable name="G_partition[3,4]" valueReference="91" causality="parameter" variability="fixed" description="air to air conductance between zones 3 and 4">
      <Real unit="W/K" start="37.5"/>
    </ScalarVariable>
  </ModelVariables>
  <ModelStructure>
    <Outputs>
      <Unknown index="7"/>
      <Unknown index="18"/>
      <Unknown index="19"/>
      <Unknown index="20"/>
      <Unknown index="31"/>
      <Unknown index="32"/>
      <Unknown index="33"/>
      <Unknown index="44"/>
      <Unknown index="45"/>
      <Unknown index="46"/>
      <Unknown index="57"/>
      <Unknown index="58"/>
      <Unknown index="59"/>
    </Outputs>
    <InitialUnknowns>
      <Unknown index="7"/>
      <Unknown index="18"/>
      <Unknown index="19"/>
      <Unknown index="20"/>
      <Unknown index="31"/>
      <Unknown index="32"/>
      <Unknown index="33"/>
      <Unknown index="44"/>
      <Unknown index="45"/>
      <Unknown index="46"/>
      <Unknown index="57"/>
      <Unknown index="58"/>
      <Unknown index="59"/>
    </InitialUnknowns>
  </ModelStructure>
</fmiModelDescription>
