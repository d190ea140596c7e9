"""Bus nodes: the diagnosis ECU, the plant (the simulator on a bus), the HIL harness
that puts both on one bus, and their commands."""
