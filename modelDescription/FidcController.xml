<?xml version="1.0" encoding="UTF-8"?>
<fmiModelDescription fmiVersion="2.0" modelName="FidcController" guid="{02548da8-2157-f006-286b-0f26235d988f}" description="Finite-time state-feedback tracking controller (FIDC, the paper&apos;s baseline) for a 2-joint arm" version="0.1.0" generationTool="robot_arm_fmu 0.1.0" variableNamingConvention="structured" numberOfEventIndicators="0">
  <CoSimulation modelIdentifier="FidcController" needsExecutionTool="false" canHandleVariableCommunicationStepSize="true" canInterpolateInputs="false" maxOutputDerivativeOrder="0" canRunAsynchronuously="false" canBeInstantiatedOnlyOncePerProcess="false" canNotUseMemoryManagementFunctions="true" canGetAndSetFMUstate="true" canSerializeFMUstate="true" providesDirectionalDerivative="false"/>
  <UnitDefinitions>
    <Unit name="rad">
      <BaseUnit rad="1"/>
      <DisplayUnit name="deg" factor="57.29577951308232"/>
    </Unit>
    <Unit name="rad/s">
      <BaseUnit s="-1" rad="1"/>
      <DisplayUnit name="deg/s" factor="57.29577951308232"/>
    </Unit>
    <Unit name="rad/s2">
      <BaseUnit s="-2" rad="1"/>
    </Unit>
    <Unit name="N.m">
      <BaseUnit kg="1" m="2" s="-2"/>
    </Unit>
    <Unit name="kg.m2">
      <BaseUnit kg="1" m="2"/>
    </Unit>
    <Unit name="N.m.s/rad">
      <BaseUnit kg="1" m="2" s="-1" rad="-1"/>
    </Unit>
  </UnitDefinitions>
  <LogCategories>
    <Category name="logEvents" description="Mode changes and the experiment&apos;s setup"/>
    <Category name="logStatusWarning" description="Calls that returned fmi2Warning"/>
    <Category name="logStatusError" description="Calls that returned fmi2Error, with the reason"/>
    <Category name="logAll" description="All of the above"/>
  </LogCategories>
  <DefaultExperiment startTime="0.0" stopTime="10.0" tolerance="1e-9" stepSize="5e-5"/>
  <ModelVariables>
    <ScalarVariable name="q[1]" valueReference="0" description="Measured angle of joint 1, sampled at the start of each step" causality="input" variability="continuous">
      <Real unit="rad" displayUnit="deg" start="0.0" min="-10000.0" max="10000.0"/>
    </ScalarVariable>
    <ScalarVariable name="q[2]" valueReference="1" description="Measured angle of joint 2, sampled at the start of each step" causality="input" variability="continuous">
      <Real unit="rad" displayUnit="deg" start="0.0" min="-10000.0" max="10000.0"/>
    </ScalarVariable>
    <ScalarVariable name="qd[1]" valueReference="2" description="Measured velocity of joint 1, sampled at the start of each step" causality="input" variability="continuous">
      <Real unit="rad/s" displayUnit="deg/s" start="0.0" min="-100000.0" max="100000.0"/>
    </ScalarVariable>
    <ScalarVariable name="qd[2]" valueReference="3" description="Measured velocity of joint 2, sampled at the start of each step" causality="input" variability="continuous">
      <Real unit="rad/s" displayUnit="deg/s" start="0.0" min="-100000.0" max="100000.0"/>
    </ScalarVariable>
    <ScalarVariable name="q_ref[1]" valueReference="4" description="Reference angle q_d of joint 1" causality="input" variability="continuous">
      <Real unit="rad" displayUnit="deg" start="0.0" min="-10000.0" max="10000.0"/>
    </ScalarVariable>
    <ScalarVariable name="q_ref[2]" valueReference="5" description="Reference angle q_d of joint 2" causality="input" variability="continuous">
      <Real unit="rad" displayUnit="deg" start="0.0" min="-10000.0" max="10000.0"/>
    </ScalarVariable>
    <ScalarVariable name="qd_ref[1]" valueReference="6" description="Reference velocity of joint 1" causality="input" variability="continuous">
      <Real unit="rad/s" displayUnit="deg/s" start="0.0" min="-100000.0" max="100000.0"/>
    </ScalarVariable>
    <ScalarVariable name="qd_ref[2]" valueReference="7" description="Reference velocity of joint 2" causality="input" variability="continuous">
      <Real unit="rad/s" displayUnit="deg/s" start="0.0" min="-100000.0" max="100000.0"/>
    </ScalarVariable>
    <ScalarVariable name="qdd_ref[1]" valueReference="8" description="Reference acceleration of joint 1" causality="input" variability="continuous">
      <Real unit="rad/s2" start="0.0" min="-10000000.0" max="10000000.0"/>
    </ScalarVariable>
    <ScalarVariable name="qdd_ref[2]" valueReference="9" description="Reference acceleration of joint 2" causality="input" variability="continuous">
      <Real unit="rad/s2" start="0.0" min="-10000000.0" max="10000000.0"/>
    </ScalarVariable>
    <ScalarVariable name="tau[1]" valueReference="10" description="Control torque of joint 1: computed from the inputs at the step&apos;s start t and held over [t, t+h]" causality="output" variability="continuous">
      <Real unit="N.m"/>
    </ScalarVariable>
    <ScalarVariable name="tau[2]" valueReference="11" description="Control torque of joint 2: computed from the inputs at the step&apos;s start t and held over [t, t+h]" causality="output" variability="continuous">
      <Real unit="N.m"/>
    </ScalarVariable>
    <ScalarVariable name="Kp[1]" valueReference="12" description="Proportional gain of joint 1" causality="parameter" variability="tunable">
      <Real start="1000.0" min="0.0" max="1000000000.0"/>
    </ScalarVariable>
    <ScalarVariable name="Kp[2]" valueReference="13" description="Proportional gain of joint 2" causality="parameter" variability="tunable">
      <Real start="1000.0" min="0.0" max="1000000000.0"/>
    </ScalarVariable>
    <ScalarVariable name="Kd[1]" valueReference="14" description="Derivative gain of joint 1" causality="parameter" variability="tunable">
      <Real start="500.0" min="0.0" max="1000000000.0"/>
    </ScalarVariable>
    <ScalarVariable name="Kd[2]" valueReference="15" description="Derivative gain of joint 2" causality="parameter" variability="tunable">
      <Real start="500.0" min="0.0" max="1000000000.0"/>
    </ScalarVariable>
    <ScalarVariable name="alpha1" valueReference="16" description="Finite-time exponent alpha1 in (0, 1]; alpha2 = 2 alpha1 / (alpha1 + 1)" causality="parameter" variability="tunable">
      <Real start="0.7" min="0.01" max="1.0"/>
    </ScalarVariable>
    <ScalarVariable name="p_nom[1]" valueReference="17" description="Nominal p1 of the controller&apos;s model M0, C0" causality="parameter" variability="fixed">
      <Real unit="kg.m2" start="0.0268" min="-10.0" max="10.0"/>
    </ScalarVariable>
    <ScalarVariable name="p_nom[2]" valueReference="18" description="Nominal p2" causality="parameter" variability="fixed">
      <Real unit="kg.m2" start="0.01528" min="-10.0" max="10.0"/>
    </ScalarVariable>
    <ScalarVariable name="p_nom[3]" valueReference="19" description="Nominal p3" causality="parameter" variability="fixed">
      <Real unit="kg.m2" start="-0.00025" min="-10.0" max="10.0"/>
    </ScalarVariable>
    <ScalarVariable name="p_nom[4]" valueReference="20" description="Nominal p4" causality="parameter" variability="fixed">
      <Real unit="kg.m2" start="0.0041" min="-10.0" max="10.0"/>
    </ScalarVariable>
    <ScalarVariable name="fv_nom[1]" valueReference="21" description="Nominal viscous friction of joint 1 (F0)" causality="parameter" variability="fixed">
      <Real unit="N.m.s/rad" start="0.6144" min="0.0" max="1000.0"/>
    </ScalarVariable>
    <ScalarVariable name="fv_nom[2]" valueReference="22" description="Nominal viscous friction of joint 2 (F0)" causality="parameter" variability="fixed">
      <Real unit="N.m.s/rad" start="0.012" min="0.0" max="1000.0"/>
    </ScalarVariable>
    <ScalarVariable name="fc_nom[1]" valueReference="23" description="Nominal Coulomb friction of joint 1 (F0)" causality="parameter" variability="fixed">
      <Real unit="N.m" start="0.8575" min="0.0" max="1000.0"/>
    </ScalarVariable>
    <ScalarVariable name="fc_nom[2]" valueReference="24" description="Nominal Coulomb friction of joint 2 (F0)" causality="parameter" variability="fixed">
      <Real unit="N.m" start="0.0447" min="0.0" max="1000.0"/>
    </ScalarVariable>
  </ModelVariables>
  <ModelStructure>
    <Outputs>
      <Unknown index="11" dependencies=""/>
      <Unknown index="12" dependencies=""/>
    </Outputs>
    <InitialUnknowns>
      <Unknown index="11" dependencies="1 2 3 4 5 6 7 8 9 10 13 14 15 16 17 18 19 20 21 22 24" dependenciesKind="dependent dependent dependent dependent dependent dependent dependent dependent dependent dependent dependent dependent dependent dependent dependent dependent dependent dependent dependent dependent dependent"/>
      <Unknown index="12" dependencies="1 2 3 4 5 6 7 8 9 10 13 14 15 16 17 19 20 21 23 25" dependenciesKind="dependent dependent dependent dependent dependent dependent dependent dependent dependent dependent dependent dependent dependent dependent dependent dependent dependent dependent dependent dependent"/>
    </InitialUnknowns>
  </ModelStructure>
</fmiModelDescription>
