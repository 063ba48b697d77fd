<?xml version="1.0" encoding="UTF-8"?>
<fmiModelDescription fmiVersion="3.0" modelName="FidcController" instantiationToken="{02548da8-2157-f006-286b-0f26235d988f}" description="Finite-time state-feedback tracking controller (FIDC, the paper&apos;s baseline) for a 2-joint arm" version="0.1.0" generationTool="robot_arm_fmu 0.1.0" variableNamingConvention="structured">
  <CoSimulation modelIdentifier="FidcController" needsExecutionTool="false" canBeInstantiatedOnlyOncePerProcess="false" canGetAndSetFMUState="true" canSerializeFMUState="true" providesDirectionalDerivatives="false" providesAdjointDerivatives="false" providesPerElementDependencies="false" canHandleVariableCommunicationStepSize="true" maxOutputDerivativeOrder="0" providesIntermediateUpdate="false" mightReturnEarlyFromDoStep="false" canReturnEarlyAfterIntermediateUpdate="false" hasEventMode="false" providesEvaluateDiscreteStates="false"/>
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
    <Category name="logStatusWarning" description="Calls that returned fmi3Warning"/>
    <Category name="logStatusError" description="Calls that returned fmi3Error, with the reason"/>
    <Category name="logAll" description="All of the above"/>
  </LogCategories>
  <DefaultExperiment startTime="0.0" stopTime="10.0" tolerance="1e-9" stepSize="5e-5"/>
  <ModelVariables>
    <Float64 name="time" valueReference="0" description="Simulation time" causality="independent" variability="continuous"/>
    <Float64 name="q" valueReference="1" description="q[1]: Measured angle of joint 1, sampled at the start of each step; q[2]: Measured angle of joint 2, sampled at the start of each step" causality="input" variability="continuous" unit="rad" displayUnit="deg" start="0.0 0.0" min="-10000.0" max="10000.0">
      <Dimension start="2"/>
    </Float64>
    <Float64 name="qd" valueReference="2" description="qd[1]: Measured velocity of joint 1, sampled at the start of each step; qd[2]: Measured velocity of joint 2, sampled at the start of each step" causality="input" variability="continuous" unit="rad/s" displayUnit="deg/s" start="0.0 0.0" min="-100000.0" max="100000.0">
      <Dimension start="2"/>
    </Float64>
    <Float64 name="q_ref" valueReference="3" description="q_ref[1]: Reference angle q_d of joint 1; q_ref[2]: Reference angle q_d of joint 2" causality="input" variability="continuous" unit="rad" displayUnit="deg" start="0.0 0.0" min="-10000.0" max="10000.0">
      <Dimension start="2"/>
    </Float64>
    <Float64 name="qd_ref" valueReference="4" description="qd_ref[1]: Reference velocity of joint 1; qd_ref[2]: Reference velocity of joint 2" causality="input" variability="continuous" unit="rad/s" displayUnit="deg/s" start="0.0 0.0" min="-100000.0" max="100000.0">
      <Dimension start="2"/>
    </Float64>
    <Float64 name="qdd_ref" valueReference="5" description="qdd_ref[1]: Reference acceleration of joint 1; qdd_ref[2]: Reference acceleration of joint 2" causality="input" variability="continuous" unit="rad/s2" start="0.0 0.0" min="-10000000.0" max="10000000.0">
      <Dimension start="2"/>
    </Float64>
    <Float64 name="tau" valueReference="6" description="tau[1]: Control torque of joint 1: computed from the inputs at the step&apos;s start t and held over [t, t+h]; tau[2]: Control torque of joint 2: computed from the inputs at the step&apos;s start t and held over [t, t+h]" causality="output" variability="continuous" initial="calculated" unit="N.m">
      <Dimension start="2"/>
    </Float64>
    <Float64 name="Kp" valueReference="7" description="Kp[1]: Proportional gain of joint 1; Kp[2]: Proportional gain of joint 2" causality="parameter" variability="tunable" initial="exact" start="1000.0 1000.0" min="0.0" max="1000000000.0">
      <Dimension start="2"/>
    </Float64>
    <Float64 name="Kd" valueReference="8" description="Kd[1]: Derivative gain of joint 1; Kd[2]: Derivative gain of joint 2" causality="parameter" variability="tunable" initial="exact" start="500.0 500.0" min="0.0" max="1000000000.0">
      <Dimension start="2"/>
    </Float64>
    <Float64 name="alpha1" valueReference="9" description="Finite-time exponent alpha1 in (0, 1]; alpha2 = 2 alpha1 / (alpha1 + 1)" causality="parameter" variability="tunable" initial="exact" start="0.7" min="0.01" max="1.0"/>
    <Float64 name="p_nom" valueReference="10" description="p_nom[1]: Nominal p1 of the controller&apos;s model M0, C0; p_nom[2]: Nominal p2; p_nom[3]: Nominal p3; p_nom[4]: Nominal p4" causality="parameter" variability="fixed" initial="exact" unit="kg.m2" start="0.0268 0.01528 -0.00025 0.0041" min="-10.0" max="10.0">
      <Dimension start="4"/>
    </Float64>
    <Float64 name="fv_nom" valueReference="11" description="fv_nom[1]: Nominal viscous friction of joint 1 (F0); fv_nom[2]: Nominal viscous friction of joint 2 (F0)" causality="parameter" variability="fixed" initial="exact" unit="N.m.s/rad" start="0.6144 0.012" min="0.0" max="1000.0">
      <Dimension start="2"/>
    </Float64>
    <Float64 name="fc_nom" valueReference="12" description="fc_nom[1]: Nominal Coulomb friction of joint 1 (F0); fc_nom[2]: Nominal Coulomb friction of joint 2 (F0)" causality="parameter" variability="fixed" initial="exact" unit="N.m" start="0.8575 0.0447" min="0.0" max="1000.0">
      <Dimension start="2"/>
    </Float64>
  </ModelVariables>
  <ModelStructure>
    <Output valueReference="6" dependencies=""/>
    <InitialUnknown valueReference="6" dependencies="1 2 3 4 5 7 8 9 10 11 12" dependenciesKind="dependent dependent dependent dependent dependent dependent dependent dependent dependent dependent dependent"/>
  </ModelStructure>
</fmiModelDescription>
