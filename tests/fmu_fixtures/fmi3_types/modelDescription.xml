<?xml version="1.0" encoding="UTF-8"?>
<!-- the test FMU of fmi3_types.c: every kind of FMI 3.0 variable (see the C file for what it computes) -->
<fmiModelDescription fmiVersion="3.0" modelName="Fmi3Types" instantiationToken="{fmi3-types-1}"
                     description="test FMU: arrays, Binary, clocks">
  <CoSimulation modelIdentifier="Fmi3Types" canHandleVariableCommunicationStepSize="true"/>
  <UnitDefinitions><Unit name="m"><BaseUnit m="1"/></Unit></UnitDefinitions>
  <ModelVariables>
    <Float64 name="time" valueReference="0" causality="independent" variability="continuous"/>
    <UInt64 name="n_s" valueReference="1" causality="structuralParameter" variability="fixed" start="4"/>
    <Float64 name="x_in" valueReference="10" causality="input" start="0"/>
    <Float64 name="x_out" valueReference="11" causality="output" unit="m"/>
    <Float64 name="u_vec" valueReference="20" causality="input" start="1 2 3"><Dimension start="3"/></Float64>
    <Float64 name="y_vec" valueReference="21" causality="output" unit="m"><Dimension start="3"/></Float64>
    <Float64 name="u_mat" valueReference="22" causality="input" start="0 0 0 0 0 0">
      <Dimension start="2"/><Dimension start="3"/>
    </Float64>
    <Float64 name="y_mat" valueReference="23" causality="output"><Dimension start="2"/><Dimension start="3"/></Float64>
    <Float64 name="u_sp" valueReference="24" causality="input" start="0 0 0 0"><Dimension valueReference="1"/></Float64>
    <Float64 name="y_sp" valueReference="25" causality="output"><Dimension valueReference="1"/></Float64>
    <Float32 name="u_f32" valueReference="30" causality="input" start="0.5 1.5"><Dimension start="2"/></Float32>
    <Float32 name="y_f32" valueReference="31" causality="output"><Dimension start="2"/></Float32>
    <Int32 name="u_i32" valueReference="40" causality="input" variability="discrete" start="0 0 0 0">
      <Dimension start="4"/>
    </Int32>
    <Int32 name="y_i32" valueReference="41" causality="output" variability="discrete"><Dimension start="4"/></Int32>
    <Boolean name="u_bool" valueReference="50" causality="input" variability="discrete" start="false true">
      <Dimension start="2"/>
    </Boolean>
    <Boolean name="y_bool" valueReference="51" causality="output" variability="discrete"><Dimension start="2"/></Boolean>
    <Binary name="u_bin" valueReference="60" causality="input" variability="discrete" maxSize="64"><Start value="0102ff"/></Binary>
    <Binary name="y_bin" valueReference="61" causality="output" variability="discrete"/>
    <Clock name="clk_in" valueReference="70" causality="input" intervalVariability="triggered"/>
    <Clock name="clk_out" valueReference="71" causality="output" intervalVariability="triggered"/>
    <Int32 name="ticks" valueReference="72" causality="output" variability="discrete" clocks="70"/>
  </ModelVariables>
  <ModelStructure>
    <Output valueReference="11" dependencies="10"/>
    <Output valueReference="21" dependencies="20"/>
    <Output valueReference="23" dependencies="22"/>
    <Output valueReference="25" dependencies="24"/>
    <Output valueReference="31" dependencies="30"/>
    <Output valueReference="41" dependencies="40"/>
    <Output valueReference="51" dependencies="50"/>
    <Output valueReference="61" dependencies="60"/>
    <Output valueReference="71" dependencies=""/>
    <Output valueReference="72" dependencies=""/>
  </ModelStructure>
</fmiModelDescription>
