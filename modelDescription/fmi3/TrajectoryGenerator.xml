<?xml version="1.0" encoding="UTF-8"?>
<fmiModelDescription fmiVersion="3.0" modelName="TrajectoryGenerator" instantiationToken="{26b41207-4a27-5c81-9899-a131e8b6ac79}" description="Reference trajectory q_ref(t), qd_ref(t), qdd_ref(t) for a 2-joint arm: the paper&apos;s sine or a quintic point-to-point move" version="0.1.0" generationTool="robot_arm_fmu 0.1.0" variableNamingConvention="structured">
  <CoSimulation modelIdentifier="TrajectoryGenerator" needsExecutionTool="false" canBeInstantiatedOnlyOncePerProcess="false" canGetAndSetFMUState="true" canSerializeFMUState="true" providesDirectionalDerivatives="false" providesAdjointDerivatives="false" providesPerElementDependencies="false" canHandleVariableCommunicationStepSize="true" maxOutputDerivativeOrder="0" providesIntermediateUpdate="false" mightReturnEarlyFromDoStep="false" canReturnEarlyAfterIntermediateUpdate="false" hasEventMode="false" providesEvaluateDiscreteStates="false"/>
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
    <Unit name="s">
      <BaseUnit s="1"/>
    </Unit>
    <Unit name="Hz">
      <BaseUnit s="-1"/>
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
    <Float64 name="q_ref" valueReference="1" description="q_ref[1]: Reference angle of joint 1 at the end of the last step (at the start time in Initialization Mode); q_ref[2]: Reference angle of joint 2 at the end of the last step (at the start time in Initialization Mode)" causality="output" variability="continuous" initial="calculated" unit="rad" displayUnit="deg">
      <Dimension start="2"/>
    </Float64>
    <Float64 name="qd_ref" valueReference="2" description="qd_ref[1]: Reference velocity of joint 1, d q_ref[1]/dt, at the same time; qd_ref[2]: Reference velocity of joint 2, d q_ref[2]/dt, at the same time" causality="output" variability="continuous" initial="calculated" unit="rad/s" displayUnit="deg/s">
      <Dimension start="2"/>
    </Float64>
    <Float64 name="qdd_ref" valueReference="3" description="qdd_ref[1]: Reference acceleration of joint 1, d2 q_ref[1]/dt2, at the same time; qdd_ref[2]: Reference acceleration of joint 2, d2 q_ref[2]/dt2, at the same time" causality="output" variability="continuous" initial="calculated" unit="rad/s2">
      <Dimension start="2"/>
    </Float64>
    <Int32 name="shape" valueReference="4" description="Trajectory shape: 0 = sine, q_ref[i] = offset[i] + amplitude[i] sin(2 pi frequency[i] t + phase[i]) + amplitude2[i] sin(2 pi frequency2[i] t + phase2[i]) (the default: the paper&apos;s q_d = sin 2 pi t, amplitude2 = 0); 1 = quintic, q_ref[i] moves from q_start[i] to q_goal[i] over [t_start, t_start + duration] along 10 s^3 - 15 s^4 + 6 s^5, s = (t - t_start)/duration, with zero velocity and acceleration at both ends, q_start[i] before and q_goal[i] after" causality="parameter" variability="fixed" initial="exact" start="0" min="0" max="1"/>
    <Float64 name="amplitude" valueReference="5" description="amplitude[1]: Sine: amplitude of joint 1; amplitude[2]: Sine: amplitude of joint 2" causality="parameter" variability="fixed" initial="exact" unit="rad" displayUnit="deg" start="1.0 1.0" min="-1000.0" max="1000.0">
      <Dimension start="2"/>
    </Float64>
    <Float64 name="frequency" valueReference="6" description="frequency[1]: Sine: frequency of joint 1 (&gt;= 0); frequency[2]: Sine: frequency of joint 2 (&gt;= 0)" causality="parameter" variability="fixed" initial="exact" unit="Hz" start="1.0 1.0" min="0.0" max="1000.0">
      <Dimension start="2"/>
    </Float64>
    <Float64 name="phase" valueReference="7" description="phase[1]: Sine: phase of joint 1; phase[2]: Sine: phase of joint 2" causality="parameter" variability="fixed" initial="exact" unit="rad" displayUnit="deg" start="0.0 0.0" min="-1000.0" max="1000.0">
      <Dimension start="2"/>
    </Float64>
    <Float64 name="offset" valueReference="8" description="offset[1]: Sine: offset of joint 1; offset[2]: Sine: offset of joint 2" causality="parameter" variability="fixed" initial="exact" unit="rad" displayUnit="deg" start="0.0 0.0" min="-1000.0" max="1000.0">
      <Dimension start="2"/>
    </Float64>
    <Float64 name="q_start" valueReference="9" description="q_start[1]: Quintic: angle of joint 1 up to t_start; q_start[2]: Quintic: angle of joint 2 up to t_start" causality="parameter" variability="fixed" initial="exact" unit="rad" displayUnit="deg" start="0.0 0.0" min="-1000.0" max="1000.0">
      <Dimension start="2"/>
    </Float64>
    <Float64 name="q_goal" valueReference="10" description="q_goal[1]: Quintic: angle of joint 1 from t_start + duration on; q_goal[2]: Quintic: angle of joint 2 from t_start + duration on" causality="parameter" variability="fixed" initial="exact" unit="rad" displayUnit="deg" start="1.0 1.0" min="-1000.0" max="1000.0">
      <Dimension start="2"/>
    </Float64>
    <Float64 name="t_start" valueReference="11" description="Quintic: time the move starts" causality="parameter" variability="fixed" initial="exact" unit="s" start="0.0" min="-1000000.0" max="1000000.0"/>
    <Float64 name="duration" valueReference="12" description="Quintic: duration of the move (&gt; 0)" causality="parameter" variability="fixed" initial="exact" unit="s" start="1.0" min="0.0" max="1000000.0"/>
    <Float64 name="amplitude2" valueReference="13" description="amplitude2[1]: Sine: amplitude of the second tone of joint 1 (0: one tone); amplitude2[2]: Sine: amplitude of the second tone of joint 2 (0: one tone)" causality="parameter" variability="fixed" initial="exact" unit="rad" displayUnit="deg" start="0.0 0.0" min="-1000.0" max="1000.0">
      <Dimension start="2"/>
    </Float64>
    <Float64 name="frequency2" valueReference="14" description="frequency2[1]: Sine: frequency of the second tone of joint 1 (&gt;= 0); frequency2[2]: Sine: frequency of the second tone of joint 2 (&gt;= 0)" causality="parameter" variability="fixed" initial="exact" unit="Hz" start="1.0 1.0" min="0.0" max="1000.0">
      <Dimension start="2"/>
    </Float64>
    <Float64 name="phase2" valueReference="15" description="phase2[1]: Sine: phase of the second tone of joint 1; phase2[2]: Sine: phase of the second tone of joint 2" causality="parameter" variability="fixed" initial="exact" unit="rad" displayUnit="deg" start="0.0 0.0" min="-1000.0" max="1000.0">
      <Dimension start="2"/>
    </Float64>
  </ModelVariables>
  <ModelStructure>
    <Output valueReference="1" dependencies=""/>
    <Output valueReference="2" dependencies=""/>
    <Output valueReference="3" dependencies=""/>
    <InitialUnknown valueReference="1" dependencies="4 5 6 7 8 9 10 11 12 13 14 15" dependenciesKind="dependent dependent dependent dependent dependent dependent dependent dependent dependent dependent dependent dependent"/>
    <InitialUnknown valueReference="2" dependencies="4 5 6 7 9 10 11 12 13 14 15" dependenciesKind="dependent dependent dependent dependent dependent dependent dependent dependent dependent dependent dependent"/>
    <InitialUnknown valueReference="3" dependencies="4 5 6 7 9 10 11 12 13 14 15" dependenciesKind="dependent dependent dependent dependent dependent dependent dependent dependent dependent dependent dependent"/>
  </ModelStructure>
</fmiModelDescription>
