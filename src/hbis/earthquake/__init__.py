"""Earthquake input: response spectra, code spectra, record scaling, response study.

``spectra``  elastic response spectra, exact for piecewise-linear ground acceleration;
``code``     NTC08 / Eurocode 8 elastic spectra and the code displacement demand (Eq 4.41);
``scaling``  scaling of a record set to a code spectrum (NTC08 rule, thesis §4.8.1);
``response`` the response study of an isolated building under a record set (imports the engine,
             so it is not exported here).

The names below are imported when first read (the spectra need scipy.signal).
"""

from __future__ import annotations

from hbis._lazy import exports

#: Public name -> the module that defines it (imported when the name is first read).
_LAZY = {
    "ElasticSpectrum": "hbis.earthquake.code",
    "code_displacement_demand": "hbis.earthquake.code",
    "damping_correction": "hbis.earthquake.code",
    "eurocode8_spectrum": "hbis.earthquake.code",
    "ntc08_spectrum": "hbis.earthquake.code",
    "ScalingResult": "hbis.earthquake.scaling",
    "scale_to_code": "hbis.earthquake.scaling",
    "ResponseSpectrum": "hbis.earthquake.spectra",
    "response_spectrum": "hbis.earthquake.spectra",
    "sdof_response": "hbis.earthquake.spectra",
}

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

__getattr__, __dir__ = exports(__name__, _LAZY)
