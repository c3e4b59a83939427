<?xml version="1.0" encoding="UTF-8"?>
<fmiModelDescription fmiVersion="3.0" modelName="StateSpace3" instantiationToken="{f0000000-0000-4000-8000-000000000004}" generationTool="moto_cosim tests (hand-written C)">
  <CoSimulation modelIdentifier="StateSpace3" canGetAndSetFMUState="true" canHandleVariableCommunicationStepSize="true"/>
  <UnitDefinitions>
    <Unit name="m"><BaseUnit m="1"/></Unit>
    <Unit name="1/s"><BaseUnit s="-1"/></Unit>
  </UnitDefinitions>
  <DefaultExperiment startTime="0" stopTime="3" stepSize="0.1"/>
  <ModelVariables>
    <Float64 name="time" valueReference="0" causality="independent" variability="continuous"/>
    <UInt64 name="n" valueReference="1" causality="structuralParameter" variability="fixed" start="2"/>
    <Float64 name="A" valueReference="2" causality="parameter" variability="fixed" unit="1/s" start="-1 2 -2 -1">
      <Dimension valueReference="1"/>
      <Dimension valueReference="1"/>
    </Float64>
    <Float64 name="B" valueReference="3" causality="parameter" variability="fixed" unit="1/s" start="1 0 0 1">
      <Dimension valueReference="1"/>
      <Dimension valueReference="1"/>
    </Float64>
    <Float64 name="x0" valueReference="4" causality="parameter" variability="fixed" unit="m" start="1 0">
      <Dimension valueReference="1"/>
    </Float64>
    <Float64 name="u" valueReference="5" causality="input" variability="continuous" unit="m" start="0 0">
      <Dimension valueReference="1"/>
    </Float64>
    <Float64 name="y" valueReference="6" causality="output" variability="continuous" unit="m">
      <Dimension valueReference="1"/>
    </Float64>
    <Float64 name="P" valueReference="7" causality="output" variability="continuous">
      <Dimension valueReference="1"/>
      <Dimension valueReference="1"/>
    </Float64>
    <Float64 name="w" valueReference="8" causality="output" variability="continuous" unit="m">
      <Dimension start="3"/>
    </Float64>
  </ModelVariables>
  <ModelStructure>
    <Output valueReference="6" dependencies=""/>
    <Output valueReference="7" dependencies=""/>
    <Output valueReference="8" dependencies=""/>
  </ModelStructure>
</fmiModelDescription>
