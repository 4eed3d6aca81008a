"""Built-in fibre types for the extended Hill law, with their sources and units.

Units: sigma0 MPa (nominal, per undeformed fibre cross-section), lambda_dot_m0 1/s (fibre
lengths per second at λ = 1), c dimensionless (S0/a of eq. 2), alpha per unit stretch
(dimensionless), beta MPa. All types use Gordon's curve of NOTES.md (:data:`DEFAULT_GORDON`).

=========  ======  =============  ===  =====  =====
name       sigma0  lambda_dot_m0  c    alpha  beta
=========  ======  =============  ===  =====  =====
type_I     0.30    4.0            6.0  100    0.01
type_IIa   0.30    12.0           4.0  100    0.01
type_IIx   0.30    20.0           3.5  100    0.01
generic    0.30    10.0           4.0  100    0.01
=========  ======  =============  ===  =====  =====

Where each value comes from (and which ones are assumptions):

* **sigma0 = 0.30 MPa**, all types. Whole human muscle produces about 0.25–0.35 MPa per
  physiological cross-section in vivo (the range behind Zajac 1989's generic model; Buchanan
  1995, the paper's ref. [11], shows that the figure varies between muscles). Single-fibre
  studies (Bottinelli et al. 1996, J. Physiol. 495:573–586) found only modest differences in
  specific tension between human fibre types, so one value for all types is an **assumption**.
* **lambda_dot_m0.** Single human fibres (Larsson & Moss 1993, J. Physiol. 472:595–614;
  Bottinelli et al. 1996) shorten several times faster unloaded when they express fast
  myosin: type I slowest, IIa intermediate, IIx (called IIB in those papers) fastest. Both
  studies measured skinned fibres at 12–15 °C, well below body temperature. The 1 : 3 : 5
  ratio used here sits within the spread they report. The absolute scale is an **assumption**:
  it is set so that a mixed muscle lands near the 10 fibre lengths/s that whole-muscle models
  use at 37 °C (Zajac 1989, Crit. Rev. Biomed. Eng. 17:359–411), which is the ``generic`` value.
* **c = S0/a.** Hill (1938, Proc. R. Soc. B 126:136–195) found a/S0 ≈ 0.25 (c = 4), the
  ``generic`` value. Bottinelli et al. 1996 report a more curved force–velocity relation (a
  smaller a/S0, a larger c) in slow fibres. The per-type values 6 / 4 / 3.5 follow that
  trend, but the numbers are an **assumption**.
* **alpha, beta** (eqs. 3 and 6). Kojic et al. 1998 and Stojanovic et al. 2007 fit these to
  their own experiments, and those fitted values were not available to this build. The values
  here are an **assumption**: with alpha = 100 and beta = 0.01 MPa the SE stretches
  ln(1 + 0.30/0.01)/100 = 3.4 % at sigma0, in line with the few per cent of series compliance
  measured in active fibres (Jewell & Wilkie 1958, J. Physiol. 143:515–540).

Calibrate against data for your own muscle before you trust absolute forces. Use
``library: <name>`` in a ``myomesh fiber`` config to start from one of these types and override
single parameters (docs/fiber.md).
"""

from __future__ import annotations

from myomesh.solver.materials.hill import FibreType

_SERIES = {"alpha": 100.0, "beta": 0.01}

FIBRE_LIBRARY: dict[str, FibreType] = {
    ft.name: ft
    for ft in (
        FibreType("type_I", sigma0=0.30, lambda_dot_m0=4.0, c=6.0, **_SERIES),
        FibreType("type_IIa", sigma0=0.30, lambda_dot_m0=12.0, c=4.0, **_SERIES),
        FibreType("type_IIx", sigma0=0.30, lambda_dot_m0=20.0, c=3.5, **_SERIES),
        FibreType("generic", sigma0=0.30, lambda_dot_m0=10.0, c=4.0, **_SERIES),
    )
}


def library_fibre(name: str) -> FibreType:
    """The built-in fibre type ``name``; raises KeyError listing the known names."""
    try:
        return FIBRE_LIBRARY[name]
    except KeyError:
        raise KeyError(f"unknown fibre type {name!r}; built-in types: "
                       f"{', '.join(FIBRE_LIBRARY)}") from None
