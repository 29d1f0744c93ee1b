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

Orbits about the primary (`ORBITS`), for the sphere of influence: the semi-major axes
of the planets and Pluto about the Sun are the J2000 mean elements of E. M. Standish,
"Keplerian Elements for Approximate Positions of the Major Planets" (JPL Solar System
Dynamics, Table 1, valid 1800-2050; Earth's is the Earth-Moon barycentre's), in au of
149,597,870,700 m (IAU 2012 Resolution B2); the Moon's about Earth is 384,400 km (NASA
GSFC Moon Fact Sheet, semi-major axis 0.3844e6 km). The Sun's gravitational parameter
`MU_SUN` is DE440's above.

Standard gravity `G0` (an exhaust velocity is `Isp * G0` for a specific impulse in
seconds): 9.80665 m/s^2 exactly, by definition (3rd CGPM, 1901).
"""

import math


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

MU_SUN = BODIES["sun"]
"""The Sun's gravitational parameter, m^3/s^2 (DE440)."""

AU = 1.495978707e11
"""The astronomical unit, m (IAU 2012 Resolution B2, exact)."""

ORBITS: dict[str, tuple[str, float]] = {
    "mercury": ("sun", 0.38709927 * AU),
    "venus": ("sun", 0.72333566 * AU),
    "earth": ("sun", 1.00000261 * AU),
    "moon": ("earth", 384_400e3),
    "mars": ("sun", 1.52371034 * AU),
    "jupiter": ("sun", 5.20288700 * AU),
    "saturn": ("sun", 9.53667594 * AU),
    "uranus": ("sun", 19.18916464 * AU),
    "neptune": ("sun", 30.06992276 * AU),
    "pluto": ("sun", 39.48211675 * AU),
}
"""The primary each body orbits and the semi-major axis of that orbit, m (the Sun has
none)."""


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


def body_of_mu(mu: float) -> str | None:
    """The name of the body whose gravitational parameter is exactly `mu`, else None."""
    return next((name for name, value in BODIES.items() if value == mu), None)


def sphere_of_influence(name: str) -> float:
    """The Laplace radius of a body by name, m: $a (\\mu/\\mu_p)^{2/5}$, with `a` the
    semi-major axis of its orbit about its primary (the Sun; Earth for the Moon) and
    $\\mu_p$ the primary's gravitational parameter (`ORBITS`).

    Inside it, the body is the better central body (the primary's pull is the smaller
    perturbation there), and the two-body problem `solve` integrates is a good model;
    an end point beyond it is still the correct two-body answer, but the primary's
    pull is no longer a small correction there. About 925,000 km
    for Earth, 66,000 km for the Moon; `inf` for the Sun (no primary).
    """
    key = _key(name)
    if key not in ORBITS:
        return math.inf
    primary, semi_major_axis = ORBITS[key]
    return semi_major_axis * (BODIES[key] / BODIES[primary]) ** 0.4
