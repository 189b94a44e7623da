"""Physics of the Nam & Hong (2002) dynamic load simulator, as pure functions of parameters.

Knows nothing of requirements.  Internal units: in, lbf, s, psi, rad/s, mA, V.
"""
from .errors import InputError, Issue
from .load_actuator import LoadActuator, effective_stiffness, plant_control, plant_freqresp, plant_num_den
from .loop import FrequencyResponse, Loops, build_loops, frequency_response
from .rig import Parameter, Rig, available_rigs, load_rig, parse_override, rig_path
from .servo_valve import SAMPLE_COLUMNS, SAMPLE_UNITS, as_samples, valve_freqresp, valve_num_den, valve_poles
from .tf import RationalTF
from .uncertainty import UncertaintyBox

__all__ = [
    "InputError", "Issue", "LoadActuator", "effective_stiffness", "plant_control", "plant_freqresp",
    "plant_num_den", "FrequencyResponse", "Loops", "build_loops", "frequency_response", "Parameter",
    "Rig", "available_rigs", "load_rig", "parse_override", "rig_path", "SAMPLE_COLUMNS", "SAMPLE_UNITS",
    "as_samples", "valve_freqresp", "valve_num_den", "valve_poles", "RationalTF", "UncertaintyBox",
]
