<?xml version="1.0" encoding="UTF-8"?>
<fmiModelDescription fmiVersion="3.0" modelName="Stair3" instantiationToken="{f0000000-0000-4000-8000-000000000005}" generationTool="moto_cosim tests (hand-written C)">
  <CoSimulation modelIdentifier="Stair3" canHandleVariableCommunicationStepSize="true"/>
  <DefaultExperiment startTime="0" stopTime="10" stepSize="0.5"/>
  <ModelVariables>
    <Float64 name="time" valueReference="0" causality="independent" variability="continuous"/>
    <Float64 name="stop_at" valueReference="1" causality="parameter" variability="fixed" start="5"/>
    <Float64 name="y" valueReference="2" causality="output" variability="continuous" initial="exact" start="0"/>
    <Int32 name="counter" valueReference="3" causality="output" variability="discrete" initial="exact" start="0"/>
  </ModelVariables>
  <ModelStructure>
    <Output valueReference="2"/>
    <Output valueReference="3"/>
  </ModelStructure>
</fmiModelDescription>
