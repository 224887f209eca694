"""vegasim: a CasADi yaw-plane launcher model, its VEGA-like mission and nominal ascent.

Public API (SI units and radians throughout)::

    load_mission(name_or_path) -> Mission
    nominal_trajectory(mission) -> pandas.DataFrame
    operating_point(mission, t, delta=None) -> OperatingPoint
    linearise(mission, t, delta=None, modes=2) -> control.StateSpace
"""
from .mission import FLAGS, Mission, MissionError, load_mission
from .trajectory import ascent_events, nominal_trajectory
from .operating_point import OperatingPoint, operating_point
from .linearise import linearise, trim
from .model import build_model
from .uncertainty import rigid_sigma_levels
from .simulation import FlightResult, simulate
from .batch import run_batch

__all__ = ["FLAGS", "Mission", "MissionError", "load_mission", "nominal_trajectory", "ascent_events",
           "OperatingPoint", "operating_point", "linearise", "trim", "build_model", "rigid_sigma_levels",
           "simulate", "run_batch", "FlightResult"]
__version__ = "0.1.0"
