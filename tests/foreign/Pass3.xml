<?xml version="1.0" encoding="UTF-8"?>
<fmiModelDescription fmiVersion="3.0" modelName="Pass3" instantiationToken="{f0000000-0000-4000-8000-000000000007}" generationTool="moto_cosim tests (hand-written C)">
  <CoSimulation modelIdentifier="Pass3" canGetAndSetFMUState="true" canHandleVariableCommunicationStepSize="true"/>
  <UnitDefinitions>
    <Unit name="m"><BaseUnit m="1"/></Unit>
  </UnitDefinitions>
  <ModelVariables>
    <Float64 name="time" valueReference="0" causality="independent" variability="continuous"/>
    <Float64 name="u" valueReference="1" causality="input" variability="continuous" start="0"/>
    <Float64 name="y" valueReference="2" causality="output" variability="continuous"/>
    <Int32 name="int_in" valueReference="3" causality="input" variability="discrete" start="0"/>
    <Int32 name="int_out" valueReference="4" causality="output" variability="discrete"/>
    <Boolean name="bool_in" valueReference="5" causality="input" variability="discrete" start="false"/>
    <Boolean name="bool_out" valueReference="6" causality="output" variability="discrete"/>
  </ModelVariables>
  <ModelStructure>
    <Output valueReference="2" dependencies="1"/>
    <Output valueReference="4" dependencies="3"/>
    <Output valueReference="6" dependencies="5"/>
  </ModelStructure>
</fmiModelDescription>
