"""Gravitational parameters of common bodies, m^3/s^2.

Sources:

- Earth: IERS Conventions (2010), IERS Technical Note 36, Table 1.1,
  GM = 3.986004418e14 m^3/s^2 (TT-compatible; also the WGS 84 value).
- Sun, Mercury, Venus, Moon, and the planetary *systems* (planet plus its moons) of
  Mars, Jupiter, Saturn, Uranus, Neptune and Pluto: JPL planetary ephemeris DE440,
  Park et al. (2021), "The JPL Planetary and Lunar Ephemerides DE440 and DE441",
  Astron. J. 161:105, Table 8 (GM in km^3/s^2, converted here to m^3/s^2).
"""

MU_EARTH = 3.986004418e14

BODIES: dict[str, float] = {
    "sun": 1.32712440041279419e20,
    "mercury": 2.2031868551e13,
    "venus": 3.24858592e14,
    "earth": MU_EARTH,
    "moon": 4.902800118e12,
    "mars": 4.2828375816e13,
    "jupiter": 1.267127641e17,
    "saturn": 3.79405848418e16,
    "uranus": 5.7945564e15,
    "neptune": 6.83652710058e15,
    "pluto": 9.755e11,
}
"""Gravitational parameter by lower-case body name, m^3/s^2."""


def body_mu(name: str) -> float:
    """The gravitational parameter of a body by name (case-insensitive), m^3/s^2."""
    try:
        return BODIES[name.strip().lower()]
    except KeyError:
        known = ", ".join(sorted(BODIES))
        raise ValueError(f"unknown body {name!r}; known bodies: {known}") from None
