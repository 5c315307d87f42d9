"""Simulators with ground truth (HD-EMG of a motor-neuron pool)."""
from nmsctl.simulate.hdemg import (
                                   Simulation,
                                   motor_neuron_pool,
                                   muap_templates,
                                   read_truth,
                                   simulate_hdemg,
                                   trapezoid,
                                   write_simulation,
)

__all__ = ["Simulation", "simulate_hdemg", "trapezoid", "motor_neuron_pool", "muap_templates",
           "write_simulation", "read_truth"]
