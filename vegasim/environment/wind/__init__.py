"""Winds: MIL-F-8785C turbulence and the Dryden filter (eq. 34), the eq. 35 build-up envelope,
tabulated profiles, the named design profiles and the wind specs of a flight (:func:`make_wind`).

Sec. 4.1.2 of the reference paper (eq. 34-35, ``paper/model-notes.md`` section 7). The modules:
``_profile`` (:class:`WindProfile`, the eq. 35 envelope :func:`buildup_profile`), ``_turbulence``
(MIL-F-8785C intensity and scale length, :func:`dryden_filter`), ``_design`` (the NASA
synthetic-profile method on a VEGA launch-site envelope and the named :data:`DESIGN_PROFILES`,
public sources), ``_spec`` (:class:`Wind`, :func:`make_wind`: steady profile plus Dryden
turbulence sampled along a flight). SI units everywhere (m, m/s, s).
"""
from ._design import (SHEAR_EXPONENT, GUST_AMPLITUDE, GUST_WAVELENGTH, BUILDUP_THICKNESS, QBO_AMPLITUDE, QBO_PRESSURE,
                      QBO_BASE, PROFILE_LEVELS, shear_buildup, one_minus_cosine_gust, design_profile, qbo_wind,
                      kourou_background, kourou_envelope, GUST_SWEEP, DesignWindSpec, DESIGN_PROFILE_SPECS, DESIGN_PROFILES,
                      design_profiles_table)
from ._profile import CSV_HEADER, ENVELOPE_PROFILE, FT, KT, WindError, WindProfile, buildup_profile
from ._spec import Wind, WindSample, WindSampler, get_profile, make_wind
from ._turbulence import (HIGH_ALT_BASE_FT, HIGH_ALT_SIGMA_MPS, HIGH_ALT_TABLE_M, H_MIN_FT, LOW_ALT_TOP_FT, L_HIGH_FT,
                          TURBULENCE_LEVELS, W20_KT, dryden_filter, turbulence_scale_length, turbulence_sigma)

__all__ = ["SHEAR_EXPONENT", "GUST_AMPLITUDE", "GUST_WAVELENGTH", "BUILDUP_THICKNESS", "QBO_AMPLITUDE",
           "QBO_PRESSURE", "QBO_BASE", "PROFILE_LEVELS", "shear_buildup", "one_minus_cosine_gust",
           "design_profile", "qbo_wind", "kourou_background", "kourou_envelope", "GUST_SWEEP", "DesignWindSpec",
           "DESIGN_PROFILE_SPECS", "DESIGN_PROFILES", "design_profiles_table", "CSV_HEADER",
           "ENVELOPE_PROFILE", "FT", "KT", "WindError", "WindProfile", "buildup_profile", "Wind",
           "WindSample", "WindSampler", "get_profile", "make_wind", "HIGH_ALT_BASE_FT", "HIGH_ALT_SIGMA_MPS",
           "HIGH_ALT_TABLE_M", "H_MIN_FT", "LOW_ALT_TOP_FT", "L_HIGH_FT", "TURBULENCE_LEVELS", "W20_KT",
           "dryden_filter", "turbulence_scale_length", "turbulence_sigma"]
