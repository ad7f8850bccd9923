"""Earthquake input: response spectra, code spectra, record scaling, response study.

``spectra``  elastic response spectra, exact for piecewise-linear ground acceleration;
``code``     NTC08 / Eurocode 8 elastic spectra and the code displacement demand (Eq 4.41);
``scaling``  scaling of a record set to a code spectrum (NTC08 rule, thesis §4.8.1);
``response`` the response study of an isolated building under a record set (imports the engine,
             so it is not imported here).
"""

from hbis.earthquake.code import (
    ElasticSpectrum,
    code_displacement_demand,
    damping_correction,
    eurocode8_spectrum,
    ntc08_spectrum,
)
from hbis.earthquake.scaling import ScalingResult, scale_to_code
from hbis.earthquake.spectra import ResponseSpectrum, response_spectrum, sdof_response

__all__ = [
    "ElasticSpectrum",
    "ResponseSpectrum",
    "ScalingResult",
    "code_displacement_demand",
    "damping_correction",
    "eurocode8_spectrum",
    "ntc08_spectrum",
    "response_spectrum",
    "scale_to_code",
    "sdof_response",
]
