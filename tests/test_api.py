"""Every public name imports from where the docs say it lives."""

import jaxbiped
from jaxbiped import model

MODEL_API = ["BipedParams", "paper_params", "from_masses", "mass_matrix", "coriolis_matrix",
             "gravity_vector", "input_matrix", "forward_dynamics", "kinetic_energy",
             "potential_energy", "angular_momentum", "impact_map", "impact", "stance_force",
             "joint_positions", "com_position", "point_jacobian", "swing_foot_position"]
TOP_API = ["optimize", "GaitSpec", "GaitSolution", "Trajectory", "default_guess", "minimize",
           "SolverOptions", "simulate_step", "walk", "PFL", "TVLQR", "Reference", "fixed_point",
           "PoincareResult", "SimOptions", "StepResult", "BipedParams", "paper_params", "from_masses"]


def test_public_names():
    for name in MODEL_API:
        assert callable(getattr(model, name)) or isinstance(getattr(model, name), type), name
    for name in TOP_API:
        assert hasattr(jaxbiped, name), name
    assert jaxbiped.__version__
