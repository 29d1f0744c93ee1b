"""Gravitational parameters and mean radii of common bodies.

Gravitational parameters, m^3/s^2:

- Earth: IERS Conventions (2010), IERS Technical Note 36, Table 1.1,
  GM = 3.986004418e14 m^3/s^2 (TT-compatible; also the WGS 84 value).
- Sun, Mercury, Venus, Moon, and the planetary *systems* (planet plus its moons) of
  Mars, Jupiter, Saturn, Uranus, Neptune and Pluto: JPL planetary ephemeris DE440,
  Park et al. (2021), "The JPL Planetary and Lunar Ephemerides DE440 and DE441",
  Astron. J. 161:105, Table 8 (GM in km^3/s^2, converted here to m^3/s^2).

Mean radii, m: Archinal et al. (2018), "Report of the IAU Working Group on Cartographic
Coordinates and Rotational Elements: 2015", Celest. Mech. Dyn. Astron. 130:22, Tables
1-5 (mean radius of the body itself, not of its system); the Sun's is the IAU 2015
Resolution B3 nominal solar radius, 695,700 km.

Standard gravity `G0` (an exhaust velocity is `Isp * G0` for a specific impulse in
seconds): 9.80665 m/s^2 exactly, by definition (3rd CGPM, 1901).
"""

MU_EARTH = 3.986004418e14

G0 = 9.80665
"""Standard gravity, m/s^2: exhaust velocity = Isp * G0."""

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

RADII: dict[str, float] = {
    "sun": 695_700e3,
    "mercury": 2_439.4e3,
    "venus": 6_051.8e3,
    "earth": 6_371.0084e3,
    "moon": 1_737.4e3,
    "mars": 3_389.50e3,
    "jupiter": 69_911e3,
    "saturn": 58_232e3,
    "uranus": 25_362e3,
    "neptune": 24_622e3,
    "pluto": 1_188.3e3,
}
"""Mean radius by lower-case body name, m. An `r0` below it is inside the body."""


def _key(name: str) -> str:
    key = name.strip().lower() if isinstance(name, str) else ""
    if key not in BODIES:
        known = ", ".join(sorted(BODIES))
        raise ValueError(f"unknown body {name!r}; known bodies: {known}")
    return key


def body_mu(name: str) -> float:
    """The gravitational parameter of a body by name (case-insensitive), m^3/s^2."""
    return BODIES[_key(name)]


def body_radius(name: str) -> float:
    """The mean radius of a body by name (case-insensitive), m."""
    return RADII[_key(name)]
