<?xml version="1.0" encoding="UTF-8"?>
<fmiModelDescription fmiVersion="2.0" modelName="Stair2" guid="{f0000000-0000-4000-8000-000000000002}" generationTool="moto_cosim tests (hand-written C)" numberOfEventIndicators="0">
  <CoSimulation modelIdentifier="Stair2" canHandleVariableCommunicationStepSize="true"/>
  <DefaultExperiment startTime="0" stopTime="10" stepSize="0.5"/>
  <ModelVariables>
    <ScalarVariable name="stop_at" valueReference="1" causality="parameter" variability="fixed"><Real start="5"/></ScalarVariable>
    <ScalarVariable name="y" valueReference="2" causality="output" variability="continuous" initial="exact"><Real start="0"/></ScalarVariable>
    <ScalarVariable name="counter" valueReference="3" causality="output" variability="discrete" initial="exact"><Integer start="0"/></ScalarVariable>
  </ModelVariables>
  <ModelStructure>
    <Outputs>
      <Unknown index="2"/>
      <Unknown index="3"/>
    </Outputs>
  </ModelStructure>
</fmiModelDescription>
