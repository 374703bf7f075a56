"""Off-road terrain: an ARIMA(p,1,0) model of the profile in distance.

The paper (Section III-B) drives its quarter car with Kern's ARIMA(8,1,0) terrain
model: an AR(8) model of the profile's *increments* (slope x spacing), integrated
once. Kern's coefficients are not available, so the default coefficients are fitted
(``tools/fit_terrain.py``) to a long profile drawn from the ISO 8608 displacement
PSD with a tire-enveloping low-pass:

.. math::

    G_d(n) = G_d(n_0) (n / n_0)^{-2} \\, |E(n)|^2, \\qquad
    |E(n)|^2 = 1 / (1 + (n / n_c)^{2 m}),

with ``n0 = 0.1`` cycles/m, ``n_c`` the enveloping cut-off and ``m`` its order.
A profile for ISO class X is the reference profile scaled by
``sqrt(Gd_X(n0) / Gd_ref(n0))``.

Everything here is pure numerics; loading the packaged JSON is the only file access
and happens in :func:`load_default_ar_model`.
"""

from __future__ import annotations

import json
from dataclasses import dataclass
from importlib import resources

import numpy as np
from numpy.typing import ArrayLike, NDArray
from scipy.linalg import solve_toeplitz
from scipy.signal import lfilter

from can_mass.errors import ConfigError

FloatArray = NDArray[np.float64]

#: ISO 8608 reference spatial frequency [cycles/m].
N0 = 0.1

#: ISO 8608 classes: geometric mean of Gd(n0) [m^3].
ISO_CLASSES: dict[str, float] = {c: 16e-6 * 4.0**i for i, c in enumerate("ABCDEFGH")}


def class_gd0(terrain_class: str) -> float:
    """Gd(n0) [m^3] of an ISO 8608 class ``"A"`` .. ``"H"``.

    Raises
    ------
    ConfigError
        If the class is not one of A-H.
    """
    try:
        return ISO_CLASSES[terrain_class]
    except (KeyError, TypeError):
        raise ConfigError(
            f"terrain_class {terrain_class!r} is not an ISO 8608 class (A..H)"
        ) from None


def envelope_gain2(n: ArrayLike, cutoff: float, order: int) -> FloatArray:
    """Squared magnitude of the tire-enveloping low-pass, Butterworth shape.

    Parameters
    ----------
    n : ndarray
        Spatial frequency [cycles/m].
    cutoff : float
        -3 dB spatial frequency n_c [cycles/m].
    order : int
        Butterworth order m.
    """
    return np.asarray(1.0 / (1.0 + (np.asarray(n) / cutoff) ** (2 * order)), dtype=np.float64)


def target_psd(n: ArrayLike, gd0: float, cutoff: float, order: int) -> FloatArray:
    """One-sided displacement PSD [m^3] the terrain model is meant to follow.

    ISO 8608 ``Gd(n) = Gd(n0) (n/n0)^-2`` times the enveloping gain ``|E(n)|^2``.
    """
    n = np.asarray(n, dtype=np.float64)
    return np.asarray(gd0 * (n / N0) ** -2 * envelope_gain2(n, cutoff, order))


def ar_increment_psd(n: ArrayLike, phi: FloatArray, sigma_e: float, ds: float) -> FloatArray:
    """One-sided PSD [m^2 / (cycles/m)] of an AR(p) increment series.

    ``u_j = sum_i phi_i u_{j-i} + sigma_e e_j`` sampled every ``ds`` metres.
    """
    n = np.asarray(n, dtype=np.float64)
    k = np.arange(1, len(phi) + 1)
    den = 1.0 - np.exp(-2j * np.pi * np.outer(n * ds, k)) @ np.asarray(phi)
    return np.asarray(2.0 * sigma_e**2 * ds / np.abs(den) ** 2)


def ar_profile_psd(n: ArrayLike, phi: FloatArray, sigma_e: float, ds: float) -> FloatArray:
    """One-sided displacement PSD [m^3] of the integrated AR(p) profile (ARIMA(p,1,0))."""
    n = np.asarray(n, dtype=np.float64)
    return np.asarray(ar_increment_psd(n, phi, sigma_e, ds) / (4.0 * np.sin(np.pi * n * ds) ** 2))


def yule_walker(x: FloatArray, order: int) -> tuple[FloatArray, float]:
    """Yule-Walker AR fit of a zero-mean series.

    Parameters
    ----------
    x : ndarray, shape (N,)
        The series (here: profile increments).
    order : int
        AR order p.

    Returns
    -------
    phi : ndarray, shape (p,)
        Coefficients of ``x_j = sum_i phi_i x_{j-i} + e_j``.
    sigma_e : float
        Standard deviation of the innovation e.
    """
    x = np.asarray(x, dtype=np.float64) - np.mean(x)
    n = len(x)
    nfft = 1 << int(np.ceil(np.log2(2 * n)))
    spec = np.fft.rfft(x, nfft)
    r = np.fft.irfft(np.abs(spec) ** 2, nfft)[: order + 1] / n  # biased ACF: always PD
    phi = np.asarray(solve_toeplitz(r[:order], r[1 : order + 1]), dtype=np.float64)
    var_e = float(r[0] - phi @ r[1 : order + 1])
    return phi, float(np.sqrt(var_e))


def ar_roots(phi: FloatArray) -> FloatArray:
    """Roots z of ``z^p - phi_1 z^(p-1) - ... - phi_p``; stable when all ``|z| < 1``."""
    return np.asarray(np.roots(np.concatenate(([1.0], -np.asarray(phi)))))


@dataclass(frozen=True)
class ArTerrainModel:
    """An ARIMA(p,1,0) terrain model in distance.

    Attributes
    ----------
    phi : tuple of float
        AR(p) coefficients of the profile increments ``u_j = z_j - z_{j-1}``.
    sigma_e : float
        Innovation std [m] for the reference level ``gd0_ref``.
    ds : float
        Distance between profile samples [m].
    gd0_ref : float
        Gd(n0) [m^3] the coefficients were fitted for.
    envelope_cutoff : float
        Tire-enveloping cut-off n_c [cycles/m] of the fitted target.
    envelope_order : int
        Butterworth order of the enveloping low-pass.
    """

    phi: tuple[float, ...]
    sigma_e: float
    ds: float
    gd0_ref: float
    envelope_cutoff: float
    envelope_order: int

    def __post_init__(self) -> None:
        if not (self.ds > 0 and np.isfinite(self.ds)):
            raise ConfigError(f"terrain ds {self.ds!r} m must be > 0")
        if not (self.sigma_e > 0 and np.isfinite(self.sigma_e)):
            raise ConfigError(f"terrain sigma_e {self.sigma_e!r} m must be > 0")
        radius = float(np.max(np.abs(ar_roots(np.asarray(self.phi))))) if self.phi else 0.0
        if radius >= 1.0:
            raise ConfigError(
                f"terrain AR polynomial has a root of modulus {radius:.6f}, must be < 1"
            )

    @property
    def order(self) -> int:
        """AR order p."""
        return len(self.phi)

    def profile_psd(self, n: ArrayLike, gd0: float) -> FloatArray:
        """Model displacement PSD [m^3] at level ``gd0`` (an ISO class's Gd(n0))."""
        scale = gd0 / self.gd0_ref
        return np.asarray(scale * ar_profile_psd(n, np.asarray(self.phi), self.sigma_e, self.ds))

    def generate(
        self, rng: np.random.Generator, n_samples: int, gd0: float, burn_in: int = 4000
    ) -> FloatArray:
        """Draw a profile ``z_j`` [m] at spacing ``ds``, ``z_0 = 0``.

        Parameters
        ----------
        rng : numpy.random.Generator
            Source of the innovations (seeded by the caller).
        n_samples : int
            Number of profile samples.
        gd0 : float
            Gd(n0) [m^3] of the wanted ISO class.
        burn_in : int
            Increments drawn and discarded first, so the AR filter starts in
            its stationary state.

        Returns
        -------
        ndarray, shape (n_samples,)
        """
        scale = self.sigma_e * np.sqrt(gd0 / self.gd0_ref)
        e = rng.standard_normal(n_samples - 1 + burn_in) * scale
        u = lfilter([1.0], np.concatenate(([1.0], -np.asarray(self.phi))), e)[burn_in:]
        return np.concatenate(([0.0], np.cumsum(u)))

    def to_json(self, **extra: object) -> str:
        """Serialize (with optional provenance fields)."""
        doc: dict[str, object] = {
            "model": f"ARIMA({self.order},1,0) in distance",
            "phi": list(self.phi),
            "sigma_e": self.sigma_e,
            "ds": self.ds,
            "gd0_ref": self.gd0_ref,
            "envelope_cutoff": self.envelope_cutoff,
            "envelope_order": self.envelope_order,
        }
        doc.update(extra)
        return json.dumps(doc, indent=2) + "\n"

    @classmethod
    def from_json(cls, text: str) -> ArTerrainModel:
        """Parse what :meth:`to_json` wrote (extra provenance fields are ignored)."""
        doc = json.loads(text)
        return cls(
            phi=tuple(float(p) for p in doc["phi"]),
            sigma_e=float(doc["sigma_e"]),
            ds=float(doc["ds"]),
            gd0_ref=float(doc["gd0_ref"]),
            envelope_cutoff=float(doc["envelope_cutoff"]),
            envelope_order=int(doc["envelope_order"]),
        )


_DEFAULT: ArTerrainModel | None = None


def load_default_ar_model() -> ArTerrainModel:
    """The packaged AR(8) coefficients (``can_mass/sim/data/terrain_ar8.json``)."""
    global _DEFAULT  # noqa: PLW0603 -- read-only cache of a packaged constant
    if _DEFAULT is None:
        text = resources.files("can_mass.sim").joinpath("data/terrain_ar8.json").read_text()
        _DEFAULT = ArTerrainModel.from_json(text)
    return _DEFAULT


def fit_ar_model(
    rng: np.random.Generator,
    *,
    order: int = 8,
    ds: float = 0.02,
    envelope_cutoff: float = 3.0,
    envelope_order: int = 2,
    n_samples: int = 1 << 22,
    gd0_ref: float = 1e-6,
) -> tuple[ArTerrainModel, FloatArray]:
    """Fit an ARIMA(order,1,0) model to a long profile drawn from the target PSD.

    The profile's increments are synthesized in the frequency domain (random phase,
    complex Gaussian amplitudes with the target increment PSD
    ``4 sin^2(pi n ds) Gd(n)``), then an AR(order) model is fitted by Yule-Walker.

    Returns
    -------
    model : ArTerrainModel
    increments : ndarray, shape (n_samples,)
        The synthesized increment series the model was fitted to.
    """
    n = np.fft.rfftfreq(n_samples, d=ds)
    target_u = np.zeros_like(n)
    n_pos = n[1:]
    target_u[1:] = (
        4.0
        * np.sin(np.pi * n_pos * ds) ** 2
        * target_psd(n_pos, gd0_ref, envelope_cutoff, envelope_order)
    )
    # irfft: var(u) = (2 / N^2) sum_k E|X_k|^2 must equal sum_k S(n_k) df, and
    # E|X_k|^2 = 2 amp^2 for independent real and imaginary parts.
    df = 1.0 / (n_samples * ds)
    amp = np.sqrt(target_u * df / 4.0) * n_samples
    spec = amp * (rng.standard_normal(len(n)) + 1j * rng.standard_normal(len(n)))
    spec[0] = 0.0
    u = np.fft.irfft(spec, n_samples)
    phi, sigma_e = yule_walker(u, order)
    model = ArTerrainModel(
        phi=tuple(float(p) for p in phi),
        sigma_e=sigma_e,
        ds=ds,
        gd0_ref=gd0_ref,
        envelope_cutoff=envelope_cutoff,
        envelope_order=envelope_order,
    )
    return model, u


def psd_fit_error_db(
    model: ArTerrainModel, n_lo: float = 0.05, n_hi: float = 5.0, points: int = 400
) -> float:
    """Largest |10 log10(model PSD / target PSD)| [dB] over ``[n_lo, n_hi]`` cycles/m."""
    n = np.geomspace(n_lo, n_hi, points)
    ratio = model.profile_psd(n, model.gd0_ref) / target_psd(
        n, model.gd0_ref, model.envelope_cutoff, model.envelope_order
    )
    return float(np.max(np.abs(10.0 * np.log10(ratio))))
