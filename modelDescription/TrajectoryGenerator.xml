<?xml version="1.0" encoding="UTF-8"?>
<fmiModelDescription fmiVersion="2.0" modelName="TrajectoryGenerator" guid="{26b41207-4a27-5c81-9899-a131e8b6ac79}" description="Reference trajectory q_ref(t), qd_ref(t), qdd_ref(t) for a 2-joint arm: the paper&apos;s sine or a quintic point-to-point move" version="0.1.0" generationTool="robot_arm_fmu 0.1.0" variableNamingConvention="structured" numberOfEventIndicators="0">
  <CoSimulation modelIdentifier="TrajectoryGenerator" needsExecutionTool="false" canHandleVariableCommunicationStepSize="true" canInterpolateInputs="false" maxOutputDerivativeOrder="0" canRunAsynchronuously="false" canBeInstantiatedOnlyOncePerProcess="false" canNotUseMemoryManagementFunctions="true" canGetAndSetFMUstate="true" canSerializeFMUstate="true" providesDirectionalDerivative="false"/>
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
    <Category name="logStatusWarning" description="Calls that returned fmi2Warning"/>
    <Category name="logStatusError" description="Calls that returned fmi2Error, with the reason"/>
    <Category name="logAll" description="All of the above"/>
  </LogCategories>
  <DefaultExperiment startTime="0.0" stopTime="10.0" tolerance="1e-9" stepSize="5e-5"/>
  <ModelVariables>
    <ScalarVariable name="q_ref[1]" valueReference="0" description="Reference angle of joint 1 at the end of the last step (at the start time in Initialization Mode)" causality="output" variability="continuous">
      <Real unit="rad" displayUnit="deg"/>
    </ScalarVariable>
    <ScalarVariable name="q_ref[2]" valueReference="1" description="Reference angle of joint 2 at the end of the last step (at the start time in Initialization Mode)" causality="output" variability="continuous">
      <Real unit="rad" displayUnit="deg"/>
    </ScalarVariable>
    <ScalarVariable name="qd_ref[1]" valueReference="2" description="Reference velocity of joint 1, d q_ref[1]/dt, at the same time" causality="output" variability="continuous">
      <Real unit="rad/s" displayUnit="deg/s"/>
    </ScalarVariable>
    <ScalarVariable name="qd_ref[2]" valueReference="3" description="Reference velocity of joint 2, d q_ref[2]/dt, at the same time" causality="output" variability="continuous">
      <Real unit="rad/s" displayUnit="deg/s"/>
    </ScalarVariable>
    <ScalarVariable name="qdd_ref[1]" valueReference="4" description="Reference acceleration of joint 1, d2 q_ref[1]/dt2, at the same time" causality="output" variability="continuous">
      <Real unit="rad/s2"/>
    </ScalarVariable>
    <ScalarVariable name="qdd_ref[2]" valueReference="5" description="Reference acceleration of joint 2, d2 q_ref[2]/dt2, at the same time" causality="output" variability="continuous">
      <Real unit="rad/s2"/>
    </ScalarVariable>
    <ScalarVariable name="shape" valueReference="0" description="Trajectory shape: 0 = sine, q_ref[i] = offset[i] + amplitude[i] sin(2 pi frequency[i] t + phase[i]) + amplitude2[i] sin(2 pi frequency2[i] t + phase2[i]) (the default: the paper&apos;s q_d = sin 2 pi t, amplitude2 = 0); 1 = quintic, q_ref[i] moves from q_start[i] to q_goal[i] over [t_start, t_start + duration] along 10 s^3 - 15 s^4 + 6 s^5, s = (t - t_start)/duration, with zero velocity and acceleration at both ends, q_start[i] before and q_goal[i] after" causality="parameter" variability="fixed">
      <Integer start="0" min="0" max="1"/>
    </ScalarVariable>
    <ScalarVariable name="amplitude[1]" valueReference="6" description="Sine: amplitude of joint 1" causality="parameter" variability="fixed">
      <Real unit="rad" displayUnit="deg" start="1.0" min="-1000.0" max="1000.0"/>
    </ScalarVariable>
    <ScalarVariable name="amplitude[2]" valueReference="7" description="Sine: amplitude of joint 2" causality="parameter" variability="fixed">
      <Real unit="rad" displayUnit="deg" start="1.0" min="-1000.0" max="1000.0"/>
    </ScalarVariable>
    <ScalarVariable name="frequency[1]" valueReference="8" description="Sine: frequency of joint 1 (&gt;= 0)" causality="parameter" variability="fixed">
      <Real unit="Hz" start="1.0" min="0.0" max="1000.0"/>
    </ScalarVariable>
    <ScalarVariable name="frequency[2]" valueReference="9" description="Sine: frequency of joint 2 (&gt;= 0)" causality="parameter" variability="fixed">
      <Real unit="Hz" start="1.0" min="0.0" max="1000.0"/>
    </ScalarVariable>
    <ScalarVariable name="phase[1]" valueReference="10" description="Sine: phase of joint 1" causality="parameter" variability="fixed">
      <Real unit="rad" displayUnit="deg" start="0.0" min="-1000.0" max="1000.0"/>
    </ScalarVariable>
    <ScalarVariable name="phase[2]" valueReference="11" description="Sine: phase of joint 2" causality="parameter" variability="fixed">
      <Real unit="rad" displayUnit="deg" start="0.0" min="-1000.0" max="1000.0"/>
    </ScalarVariable>
    <ScalarVariable name="offset[1]" valueReference="12" description="Sine: offset of joint 1" causality="parameter" variability="fixed">
      <Real unit="rad" displayUnit="deg" start="0.0" min="-1000.0" max="1000.0"/>
    </ScalarVariable>
    <ScalarVariable name="offset[2]" valueReference="13" description="Sine: offset of joint 2" causality="parameter" variability="fixed">
      <Real unit="rad" displayUnit="deg" start="0.0" min="-1000.0" max="1000.0"/>
    </ScalarVariable>
    <ScalarVariable name="q_start[1]" valueReference="14" description="Quintic: angle of joint 1 up to t_start" causality="parameter" variability="fixed">
      <Real unit="rad" displayUnit="deg" start="0.0" min="-1000.0" max="1000.0"/>
    </ScalarVariable>
    <ScalarVariable name="q_start[2]" valueReference="15" description="Quintic: angle of joint 2 up to t_start" causality="parameter" variability="fixed">
      <Real unit="rad" displayUnit="deg" start="0.0" min="-1000.0" max="1000.0"/>
    </ScalarVariable>
    <ScalarVariable name="q_goal[1]" valueReference="16" description="Quintic: angle of joint 1 from t_start + duration on" causality="parameter" variability="fixed">
      <Real unit="rad" displayUnit="deg" start="1.0" min="-1000.0" max="1000.0"/>
    </ScalarVariable>
    <ScalarVariable name="q_goal[2]" valueReference="17" description="Quintic: angle of joint 2 from t_start + duration on" causality="parameter" variability="fixed">
      <Real unit="rad" displayUnit="deg" start="1.0" min="-1000.0" max="1000.0"/>
    </ScalarVariable>
    <ScalarVariable name="t_start" valueReference="18" description="Quintic: time the move starts" causality="parameter" variability="fixed">
      <Real unit="s" start="0.0" min="-1000000.0" max="1000000.0"/>
    </ScalarVariable>
    <ScalarVariable name="duration" valueReference="19" description="Quintic: duration of the move (&gt; 0)" causality="parameter" variability="fixed">
      <Real unit="s" start="1.0" min="0.0" max="1000000.0"/>
    </ScalarVariable>
    <ScalarVariable name="amplitude2[1]" valueReference="20" description="Sine: amplitude of the second tone of joint 1 (0: one tone)" causality="parameter" variability="fixed">
      <Real unit="rad" displayUnit="deg" start="0.0" min="-1000.0" max="1000.0"/>
    </ScalarVariable>
    <ScalarVariable name="amplitude2[2]" valueReference="21" description="Sine: amplitude of the second tone of joint 2 (0: one tone)" causality="parameter" variability="fixed">
      <Real unit="rad" displayUnit="deg" start="0.0" min="-1000.0" max="1000.0"/>
    </ScalarVariable>
    <ScalarVariable name="frequency2[1]" valueReference="22" description="Sine: frequency of the second tone of joint 1 (&gt;= 0)" causality="parameter" variability="fixed">
      <Real unit="Hz" start="1.0" min="0.0" max="1000.0"/>
    </ScalarVariable>
    <ScalarVariable name="frequency2[2]" valueReference="23" description="Sine: frequency of the second tone of joint 2 (&gt;= 0)" causality="parameter" variability="fixed">
      <Real unit="Hz" start="1.0" min="0.0" max="1000.0"/>
    </ScalarVariable>
    <ScalarVariable name="phase2[1]" valueReference="24" description="Sine: phase of the second tone of joint 1" causality="parameter" variability="fixed">
      <Real unit="rad" displayUnit="deg" start="0.0" min="-1000.0" max="1000.0"/>
    </ScalarVariable>
    <ScalarVariable name="phase2[2]" valueReference="25" description="Sine: phase of the second tone of joint 2" causality="parameter" variability="fixed">
      <Real unit="rad" displayUnit="deg" start="0.0" min="-1000.0" max="1000.0"/>
    </ScalarVariable>
  </ModelVariables>
  <ModelStructure>
    <Outputs>
      <Unknown index="1" dependencies=""/>
      <Unknown index="2" dependencies=""/>
      <Unknown index="3" dependencies=""/>
      <Unknown index="4" dependencies=""/>
      <Unknown index="5" dependencies=""/>
      <Unknown index="6" dependencies=""/>
    </Outputs>
    <InitialUnknowns>
      <Unknown index="1" dependencies="7 8 10 12 14 16 18 20 21 22 24 26" dependenciesKind="dependent dependent dependent dependent dependent dependent dependent dependent dependent dependent dependent dependent"/>
      <Unknown index="2" dependencies="7 9 11 13 15 17 19 20 21 23 25 27" dependenciesKind="dependent dependent dependent dependent dependent dependent dependent dependent dependent dependent dependent dependent"/>
      <Unknown index="3" dependencies="7 8 10 12 16 18 20 21 22 24 26" dependenciesKind="dependent dependent dependent dependent dependent dependent dependent dependent dependent dependent dependent"/>
      <Unknown index="4" dependencies="7 9 11 13 17 19 20 21 23 25 27" dependenciesKind="dependent dependent dependent dependent dependent dependent dependent dependent dependent dependent dependent"/>
      <Unknown index="5" dependencies="7 8 10 12 16 18 20 21 22 24 26" dependenciesKind="dependent dependent dependent dependent dependent dependent dependent dependent dependent dependent dependent"/>
      <Unknown index="6" dependencies="7 9 11 13 17 19 20 21 23 25 27" dependenciesKind="dependent dependent dependent dependent dependent dependent dependent dependent dependent dependent dependent"/>
    </InitialUnknowns>
  </ModelStructure>
</fmiModelDescription>
