"""Seeded sea state for the simulator: steady current, gusty wind and irregular waves.

Everything random is drawn once, at construction, from ``numpy.random.default_rng(seed)``:
the gust and wave processes are sums of sinusoids with fixed random phases, so a run is a pure
function of its seed and of time (it does not depend on the step size or on how often it is
evaluated). Directions follow the sailors' conventions: the current sets TOWARD its direction,
wind and waves come FROM theirs; all in degrees clockwise from north.

Magnitudes are sized for MARV (3.35 m long, 1.10 m beam, 480 kg with rider):
- wind: quadratic air load on the above-water area (hull plus a seated rider), minus the still-air
  part that the coast-down drag polynomial already contains, so ``wind=(0, ...)`` is no wind;
- waves: long-wave (Froude-Krylov plus added-mass) first-order forces from the surface particle
  acceleration, attenuated over the hull length and the draft, plus a small mean drift force.
"""

from __future__ import annotations

import math

import numpy as np

from marv_autopilot.core.model import THESIS_MODEL, VesselModel

G = 9.81
RHO_AIR = 1.225
# Above-water projected areas (m^2): frontal = 1.1 m beam x ~0.45 m freeboard + rider ~0.45 m^2;
# lateral = 3.35 m x ~0.45 m + rider ~0.45 m^2.
AREA_FRONTAL = 0.95
AREA_LATERAL = 1.95
# Wind-load coefficients (Isherwood-like shapes for a small open craft): X ~ cos, Y ~ sin and
# N ~ sin(2 gamma) of the relative air's direction. The seated rider puts the centre of windage
# aft of the CG, so the sign of CN makes a drifting boat weathervane bow-to-wind.
CX_WIND = 0.6
CY_WIND = 0.9
CN_WIND = 0.08   # yaw moment coefficient, per (A_lateral * L)
GUST_INTENSITY = 0.15
"""Gust standard deviation as a fraction of the mean wind (open water, 2-3 m height)."""
GUST_COMPONENTS = 24
WAVE_COMPONENTS = 30
DRIFT_COEFF = 0.03
"""Mean drift force per 1/2 rho g sum(a_i^2) per metre of exposed length: a short, light hull
reflects little of the sea, so Hs = 1 m beam-on pushes with ~60 N (leeway ~0.4 m/s)."""


def _direction_ned(deg: float) -> tuple[float, float]:
    a = math.radians(deg)
    return math.cos(a), math.sin(a)


def _check(name: str, values: tuple[float, ...] | None, n: int) -> tuple[float, ...] | None:
    if values is None:
        return None
    try:
        out = tuple(float(x) for x in values)
    except (TypeError, ValueError):
        raise ValueError(f"{name} must be {n} numbers, got {values!r}") from None
    if len(out) != n or not all(math.isfinite(x) for x in out):
        raise ValueError(f"{name} must be {n} finite numbers, got {values!r}")
    if out[0] < 0:
        raise ValueError(f"{name}: {out[0]} must not be negative")
    return out


class Environment:
    """The disturbances a ``VesselSim`` feels; ``None`` for any of them leaves it out.

    ``current=(speed m/s, toward deg)``, ``wind=(mean speed m/s, from deg)``,
    ``waves=(Hs m, peak period s, from deg)``.
    """

    def __init__(self, seed: int = 0, current: tuple[float, float] | None = None,
                 wind: tuple[float, float] | None = None,
                 waves: tuple[float, float, float] | None = None,
                 model: VesselModel = THESIS_MODEL) -> None:
        self.seed = int(seed)
        self.current = _check("current", current, 2)
        self.wind = _check("wind", wind, 2)
        self.waves = _check("waves", waves, 3)
        if self.waves is not None and self.waves[0] > 0 and self.waves[1] <= 0:
            raise ValueError(f"waves: peak period must be > 0 s, got {self.waves[1]}")
        rng = np.random.default_rng(self.seed)
        if self.current is not None:
            cn, ce = _direction_ned(self.current[1])
            self.current_ned = (self.current[0] * cn, self.current[0] * ce)
        else:
            self.current_ned = (0.0, 0.0)
        self._L = model.L
        self._setup_wind(rng)
        self._setup_waves(rng, model)

    # --- wind ----------------------------------------------------------------------------
    def _setup_wind(self, rng: np.random.Generator) -> None:
        """Gusts: the Davenport spectrum discretised into components with random phases."""
        self._wind_on = self.wind is not None and self.wind[0] > 0
        if not self._wind_on:
            return
        speed, from_deg = self.wind
        # wind blows TOWARD from_deg + 180
        self._wind_dir = _direction_ned(from_deg + 180.0)
        sigma = GUST_INTENSITY * speed
        f = np.geomspace(0.005, 0.5, GUST_COMPONENTS)   # Hz: gust periods 2-200 s
        df = np.gradient(f)
        x = 1200.0 * f / speed                          # Davenport, L = 1200 m
        s = (2.0 / 3.0) * x**2 / (f * (1.0 + x**2) ** (4.0 / 3.0))
        s *= sigma**2 / np.sum(s * df)                  # scale to the chosen gust variance
        self._gust_amp = np.sqrt(2.0 * s * df)
        self._gust_w = 2.0 * math.pi * f
        self._gust_phase = rng.uniform(0.0, 2.0 * math.pi, GUST_COMPONENTS)

    def wind_speed(self, t: float) -> float:
        """Wind speed (m/s) at time t: mean plus gust, never negative."""
        if not self._wind_on:
            return 0.0
        gust = float(np.dot(self._gust_amp, np.cos(self._gust_w * t + self._gust_phase)))
        return max(0.0, self.wind[0] + gust)

    def _air_load(self, ua: float, va: float) -> tuple[float, float, float]:
        """Air load on the craft for air velocity (ua, va) relative to it in body axes."""
        vr2 = ua * ua + va * va
        if vr2 == 0.0:
            return 0.0, 0.0, 0.0
        gamma = math.atan2(va, ua)                      # angle the relative air comes along
        q = 0.5 * RHO_AIR * vr2
        return (q * CX_WIND * AREA_FRONTAL * math.cos(gamma),
                q * CY_WIND * AREA_LATERAL * math.sin(gamma),
                q * CN_WIND * AREA_LATERAL * self._L * math.sin(2.0 * gamma))

    def _wind_tau(self, t: float, psi: float, u: float, v: float) -> tuple[float, float, float]:
        w = self.wind_speed(t)
        c, s = math.cos(psi), math.sin(psi)
        wn, we = w * self._wind_dir[0], w * self._wind_dir[1]
        uw, vw = c * wn + s * we, -s * wn + c * we       # wind velocity in body axes
        with_wind = self._air_load(uw - u, vw - v)
        still = self._air_load(-u, -v)                    # already in the coast-down drag
        return (with_wind[0] - still[0], with_wind[1] - still[1], with_wind[2] - still[2])

    # --- waves ---------------------------------------------------------------------------
    def _setup_waves(self, rng: np.random.Generator, model: VesselModel) -> None:
        """JONSWAP (gamma 3.3) spectrum cut into components with random phases and headings."""
        self._waves_on = self.waves is not None and self.waves[0] > 0
        if not self._waves_on:
            return
        hs, tp, from_deg = self.waves
        wp = 2.0 * math.pi / tp
        # one component per band at a random frequency inside it: equal spacing would repeat
        # the whole sea every 2 pi / dw (about 12 peak periods)
        edges = np.linspace(0.6 * wp, 3.0 * wp, WAVE_COMPONENTS + 1)
        dw = edges[1] - edges[0]
        w = edges[:-1] + rng.uniform(0.0, 1.0, WAVE_COMPONENTS) * dw
        sig = np.where(w <= wp, 0.07, 0.09)
        peak = 3.3 ** np.exp(-((w - wp) ** 2) / (2.0 * sig**2 * wp**2))
        s = w**-5.0 * np.exp(-1.25 * (wp / w) ** 4) * peak
        s *= (hs**2 / 16.0) / np.sum(s * dw)             # m0 = Hs^2 / 16
        mean_dir = math.radians(from_deg + 180.0)        # waves travel TOWARD from + 180
        self._wave_a = np.sqrt(2.0 * s * dw)
        self._wave_w = w
        self._wave_k = w**2 / G                          # deep water dispersion
        # short-crested sea: headings spread uniformly over +/-30 deg about the mean
        self._wave_beta = mean_dir + rng.uniform(-1.0, 1.0, WAVE_COMPONENTS) * math.radians(30.0)
        self._wave_kn = self._wave_k * np.cos(self._wave_beta)
        self._wave_ke = self._wave_k * np.sin(self._wave_beta)
        self._wave_phase = rng.uniform(0.0, 2.0 * math.pi, WAVE_COMPONENTS)
        # particle acceleration amplitude w^2 a at mid-draft
        self._wave_acc = w**2 * self._wave_a * np.exp(-self._wave_k * model.a / 2.0)
        # a floating body displaces its own mass, so Froude-Krylov plus added mass is the
        # model's effective mass times the water's acceleration: a short hull rides the orbits
        self._m_u, self._m_v = model.m_u, model.m_v
        self._n_scale = model.m_v * model.L**2 / 12.0
        self._wave_acc_k = self._wave_acc * self._wave_k
        self._B = 2.0 * model.b
        self._mean_dir = mean_dir
        self._drift = DRIFT_COEFF * 0.5 * model.rho * G * float(np.sum(self._wave_a**2))

    def wave_elevation(self, t: float, north: float = 0.0, east: float = 0.0) -> float:
        """Surface elevation (m, up) at a point of the NED plane."""
        if not self._waves_on:
            return 0.0
        theta = self._wave_w * t - self._wave_kn * north - self._wave_ke * east + self._wave_phase
        return float(np.dot(self._wave_a, np.cos(theta)))

    def _wave_tau(self, t: float, north: float, east: float, psi: float) -> tuple[float, float, float]:
        theta = self._wave_w * t - self._wave_kn * north - self._wave_ke * east + self._wave_phase
        chi = self._wave_beta - psi                      # travel direction relative to the bow
        cos_chi, sin_chi = np.cos(chi), np.sin(chi)
        # phase change over half the hull; both attenuations below are even in z, 1 at z -> 0
        z = 0.5 * self._L * self._wave_k * cos_chi
        z = np.where(np.abs(z) < 1e-3, 1e-3, z)
        sin_z = np.sin(z)
        sinc = sin_z / z                                  # mean of the load along the hull
        arm = 3.0 * (sin_z - z * np.cos(z)) / z**3       # its moment, / (k cos chi L^3 / 12)
        a_sin = self._wave_acc * sinc * np.sin(theta)
        x = -self._m_u * float(np.dot(a_sin, cos_chi))
        y = -self._m_v * float(np.dot(a_sin, sin_chi))
        n = self._n_scale * float(np.dot(self._wave_acc_k * sin_chi * cos_chi * arm, np.cos(theta)))
        # mean drift along the mean travel direction, on the length the sea sees
        rel = self._mean_dir - psi
        exposed = abs(self._L * math.sin(rel)) + abs(self._B * math.cos(rel))
        f = self._drift * exposed
        return x + f * math.cos(rel), y + f * math.sin(rel), n

    # --- what the hull asks for ----------------------------------------------------------
    @property
    def exerts_forces(self) -> bool:
        """False when there is neither wind nor waves: ``tau_env`` is then zero at all times."""
        return self._wind_on or self._waves_on

    def tau_env(self, t: float, eta: tuple[float, float, float],
                nu: tuple[float, float, float]) -> tuple[float, float, float]:
        """Wind and wave forces [X, Y, N] (N, N, N m) in body axes; ``nu`` is over ground.

        The current is not a force: ``VesselSim`` takes it through the relative velocity.
        """
        x = y = n = 0.0
        if self._wind_on:
            x, y, n = self._wind_tau(t, eta[2], nu[0], nu[1])
        if self._waves_on:
            wx, wy, wn = self._wave_tau(t, eta[0], eta[1], eta[2])
            x, y, n = x + wx, y + wy, n + wn
        return x, y, n
