"""The robot behind LCM: the protocol's messages and LeafSystems, the hardware station,
make_station (simulated or hardware, by scenario.hardware), run-hardware, emulate-robot,
Algorithm 1's collection on the robot and the run log (docs/hardware_protocol.md)."""
