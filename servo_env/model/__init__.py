"""The plant model: parameters, orifices, signals, the equations and their integrator."""
