<?xml version="1.0" encoding="UTF-8"?>
<fmiModelDescription fmiVersion="3.0" modelName="Ball3" instantiationToken="{f0000000-0000-4000-8000-000000000006}" generationTool="moto_cosim tests (hand-written C)">
  <CoSimulation modelIdentifier="Ball3" canGetAndSetFMUState="true" canHandleVariableCommunicationStepSize="true"/>
  <UnitDefinitions>
    <Unit name="m"><BaseUnit m="1"/></Unit>
    <Unit name="m/s"><BaseUnit m="1" s="-1"/></Unit>
    <Unit name="m/s2"><BaseUnit m="1" s="-2"/></Unit>
  </UnitDefinitions>
  <DefaultExperiment startTime="0" stopTime="3" stepSize="0.01"/>
  <ModelVariables>
    <Float64 name="time" valueReference="0" causality="independent" variability="continuous"/>
    <Float64 name="h" valueReference="1" causality="output" variability="continuous" unit="m" initial="exact" start="1"/>
    <Float64 name="v" valueReference="2" causality="output" variability="continuous" unit="m/s" initial="exact" start="0"/>
    <Float64 name="g" valueReference="3" causality="parameter" variability="fixed" unit="m/s2" start="9.81"/>
    <Float64 name="e" valueReference="4" causality="parameter" variability="tunable" start="0.7"/>
    <Float64 name="h0" valueReference="5" causality="parameter" variability="fixed" unit="m" start="1"/>
    <Int32 name="bounces" valueReference="6" causality="output" variability="discrete" initial="exact" start="0"/>
  </ModelVariables>
  <ModelStructure>
    <Output valueReference="1"/>
    <Output valueReference="2"/>
    <Output valueReference="6"/>
  </ModelStructure>
</fmiModelDescription>
