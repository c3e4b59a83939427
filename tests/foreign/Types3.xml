<?xml version="1.0" encoding="UTF-8"?>
<fmiModelDescription fmiVersion="3.0" modelName="Types3" instantiationToken="{f0000000-0000-4000-8000-000000000003}" generationTool="moto_cosim tests (hand-written C)">
  <CoSimulation modelIdentifier="Types3" canGetAndSetFMUState="true" canHandleVariableCommunicationStepSize="true"/>
  <UnitDefinitions>
    <Unit name="s"><BaseUnit s="1"/></Unit>
  </UnitDefinitions>
  <TypeDefinitions>
    <EnumerationType name="Option">
      <Item name="first" value="1"/>
      <Item name="second" value="2"/>
      <Item name="third" value="3"/>
    </EnumerationType>
  </TypeDefinitions>
  <DefaultExperiment startTime="0" stopTime="2" stepSize="0.5"/>
  <ModelVariables>
    <Float64 name="time" valueReference="0" causality="independent" variability="continuous"/>
    <Float32 name="Float32_input" valueReference="1" causality="input" variability="discrete" start="0.1"/>
    <Float32 name="Float32_output" valueReference="2" causality="output" variability="discrete"/>
    <Float64 name="Float64_input" valueReference="3" causality="input" variability="discrete" start="0.3333333333333333"/>
    <Float64 name="Float64_output" valueReference="4" causality="output" variability="discrete">
      <Alias name="Float64_alias" description="an FMI 3.0 alias of Float64_output"/>
    </Float64>
    <Int8 name="Int8_input" valueReference="5" causality="input" variability="discrete" start="-128"/>
    <Int8 name="Int8_output" valueReference="6" causality="output" variability="discrete"/>
    <UInt8 name="UInt8_input" valueReference="7" causality="input" variability="discrete" start="255"/>
    <UInt8 name="UInt8_output" valueReference="8" causality="output" variability="discrete"/>
    <Int16 name="Int16_input" valueReference="9" causality="input" variability="discrete" start="-32768"/>
    <Int16 name="Int16_output" valueReference="10" causality="output" variability="discrete"/>
    <UInt16 name="UInt16_input" valueReference="11" causality="input" variability="discrete" start="65535"/>
    <UInt16 name="UInt16_output" valueReference="12" causality="output" variability="discrete"/>
    <Int32 name="Int32_input" valueReference="13" causality="input" variability="discrete" start="-2147483648"/>
    <Int32 name="Int32_output" valueReference="14" causality="output" variability="discrete"/>
    <UInt32 name="UInt32_input" valueReference="15" causality="input" variability="discrete" start="4294967295"/>
    <UInt32 name="UInt32_output" valueReference="16" causality="output" variability="discrete"/>
    <Int64 name="Int64_input" valueReference="17" causality="input" variability="discrete" start="-9223372036854775807"/>
    <Int64 name="Int64_output" valueReference="18" causality="output" variability="discrete"/>
    <UInt64 name="UInt64_input" valueReference="19" causality="input" variability="discrete" start="18446744073709551615"/>
    <UInt64 name="UInt64_output" valueReference="20" causality="output" variability="discrete"/>
    <Boolean name="Boolean_input" valueReference="21" causality="input" variability="discrete" start="true"/>
    <Boolean name="Boolean_output" valueReference="22" causality="output" variability="discrete"/>
    <String name="String_input" valueReference="23" causality="input" variability="discrete">
      <Start value="hello, world"/>
    </String>
    <String name="String_output" valueReference="24" causality="output" variability="discrete"/>
    <Binary name="Binary_input" valueReference="25" causality="input" variability="discrete">
      <Start value="0a0bff"/>
    </Binary>
    <Binary name="Binary_output" valueReference="26" causality="output" variability="discrete"/>
    <Enumeration name="Enumeration_input" declaredType="Option" valueReference="27" causality="input" variability="discrete" start="2"/>
    <Enumeration name="Enumeration_output" declaredType="Option" valueReference="28" causality="output" variability="discrete"/>
    <Float32 name="ramp" valueReference="29" causality="output" variability="continuous" unit="s"/>
    <UInt64 name="count" valueReference="30" causality="output" variability="discrete"/>
  </ModelVariables>
  <ModelStructure>
    <Output valueReference="2" dependencies="1"/>
    <Output valueReference="4" dependencies="3"/>
    <Output valueReference="6" dependencies="5"/>
    <Output valueReference="8" dependencies="7"/>
    <Output valueReference="10" dependencies="9"/>
    <Output valueReference="12" dependencies="11"/>
    <Output valueReference="14" dependencies="13"/>
    <Output valueReference="16" dependencies="15"/>
    <Output valueReference="18" dependencies="17"/>
    <Output valueReference="20" dependencies="19"/>
    <Output valueReference="22" dependencies="21"/>
    <Output valueReference="24" dependencies="23"/>
    <Output valueReference="26" dependencies="25"/>
    <Output valueReference="28" dependencies="27"/>
    <Output valueReference="29" dependencies=""/>
    <Output valueReference="30" dependencies=""/>
  </ModelStructure>
</fmiModelDescription>
