"""Frequency-domain ride comfort: transfer functions of the linearised vehicle, floor PSDs
from the track PSDs, and EN 12299 mean comfort `N_MV` without a time-domain run.

**Linear model** (`rail_input_model`): at the static state on perfect track, autodiff gives
`ẋ = A x + Σ_w B_w r_w(t)`, `z = C x + Σ_w D_w r_w(t)`, with `r_w = [y_L, y_R, z_L, z_R]`
the rails under wheelset `w`. Wheelset `w` runs `x_w` ahead of the car body's centre, so it
meets the track the car body's centre meets `τ_w = x_w / V` later: `r_w(t) = r(V (t + τ_w))`,
`R_w(ω) = e^{jωτ_w} R(ω)` (the wheelbase filter).

**Track input** (`RailSpectra`): independent random components `c` (vertical profile,
alignment, cross-level, gauge) with one-sided PSDs `S_c(Ω)` in m²/(rad/m), loading the
rails through a mixing matrix `r = M c` (left rail only, thesis §6.2.1: `z_L` = vertical,
`y_L` = alignment). In time at speed `V`, `G_c(f) = S_c(2πf/V) · 2π/V` in m²/Hz (the same
variance: `S dΩ = G df`), zero outside the realised wavelength band.

**Floor PSD**: `G_p(f) = Σ_c |H_pc(f)|² G_c(f)` with
`H_pc = C (jωI − A)⁻¹ B̃_c(ω) + D̃_c(ω)`, `B̃_c = Σ_w e^{jωτ_w} B_w M_c`: one-sided, (m/s²)²/Hz.
The resolvent is applied through the eigendecomposition `A = V Λ V⁻¹` (one per model, then
O(n) per frequency). Its derivative is written out (`jax.custom_jvp`):
`dH = C R (dA R B̃ + dB̃) + dC R B̃ + dD̃`, `R = (jωI − A)⁻¹`, also through `V`, so repeated
or close eigenvalues (four alike wheelsets) do not enter the derivative (differentiating
the eigenvectors would divide by their eigenvalue gaps).

**From PSD to N_MV** (EN 12299 §6.7.2; thesis Eq. 6.3). For each axis the weighted floor
acceleration (`Wd` for x and y, `Wb` for z) is a stationary Gaussian process of one-sided
PSD `G_w = |W|² G_p`, variance `σ² = ∫ G_w df` and autocovariance
`ρ(τ) = ∫ G_w cos 2πfτ df`. Its mean square over one block `T = 5 s`,
`m = (1/T) ∫₀ᵀ a_w² dt`, has mean `σ²` and, for a Gaussian process,
`Var m = (4/T) ∫₀ᵀ (1 − τ/T) ρ(τ)² dτ`. `m` is taken as a scaled χ² variable with the same
two moments (Satterthwaite's approximation): `m ≈ σ² χ²_ν/ν`, `ν = 2σ⁴/Var m` degrees of
freedom, so the 95th percentile of the 5-s r.m.s. values is
`a_P95 = σ √(χ²_{ν, 0.95}/ν)` (the χ² quantile by Wilson & Hilferty's cube-root formula).
`N_MV = 6 √(a_XP95² + a_YP95² + a_ZP95²)`. This is the population quantile; the standard's
estimate from sixty blocks scatters about it with the spread of `nmv_spread`. The plain
r.m.s. (`6 √Σσ²`) is returned too (`nmv_rms`).

Frequencies are a uniform grid `f_k = k Δf` (default Δf = 0.05 Hz up to 80 Hz): `ρ(τ)` is
then one real FFT, exact on the grid for `τ < 1/(2Δf)`.
"""

import math

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
from jaxtyping import Array, ArrayLike, Complex, Float

from .._checks import check_positive, is_concrete
from ..irregularities import AbstractTrackSpectrum, NoTrackIrregularity
from ..metrics import BLOCK_DURATION_S, weighting
from ..system import AbstractSystem

__all__ = [
    "FrequencyComfort",
    "RailInputModel",
    "RailSpectra",
    "comfort_frequency_grid",
    "comfort_from_psd",
    "excited_window",
    "floor_acceleration_psd",
    "frequency_response",
    "mean_comfort_frequency_domain",
    "nmv_spread",
    "rail_input_model",
]

# z_{0.95} of the standard normal distribution
_Z95 = 1.6448536269514722
_AXIS_WEIGHTINGS = ("Wd", "Wd", "Wb")
DEFAULT_FREQUENCY_STEP = 0.05  # Hz: 4 points per 1/T (T = 5 s); halving it moves N_MV < 0.1 %
DEFAULT_MAX_FREQUENCY = 80.0  # Hz: Wb/Wd band limit region; track input stops lower


class RailInputModel(eqx.Module):
    """The linearised system with the rails under the wheelsets as inputs.

    - `A`: (n, n) state matrix (1/s), `B`: (n, w, 4) input matrices per wheelset `w` and
      rail component `[y_L, y_R, z_L, z_R]`, `C`: (p, n), `D`: (p, w, 4) for the outputs
      flattened to `p` entries (e.g. six floor points × x, y, z).
    - `delays`: (w,) `τ_w = x_w / V` (s), `x_w` the wheelset's distance ahead of the car
      body's centre: it meets each track point `τ_w` earlier, `r_w(t) = r(V(t + τ_w))`.
    - `speed`: V (m/s); `state`: the linearisation point (n,).
    - `output_shape`: shape of one output before flattening (static).
    """

    A: Float[Array, "n n"]
    B: Float[Array, "n w 4"]
    C: Float[Array, "p n"]
    D: Float[Array, "p w 4"]
    delays: Float[Array, " w"]
    speed: Float[Array, ""]
    state: Float[Array, " n"]
    output_shape: tuple[int, ...] = eqx.field(static=True)

    def growth_rate(self) -> Float[Array, ""]:
        """Largest real part of the eigenvalues of `A` (1/s): > 0 means unstable (no
        stationary response, the frequency-domain results are meaningless)."""
        return jnp.max(jnp.linalg.eigvals(jax.lax.stop_gradient(self.A)).real)


def rail_input_model(
    system: AbstractSystem, output: str = "floor_acceleration", *, time: float = 0.0
) -> RailInputModel:
    """`A, B, C, D` of `system` (e.g. `ComfortVehicleOnTrack`) by `jax.jacfwd`, about its
    static state on perfect track (the system's irregularity is replaced by none).

    The system class must offer `rail_input_field(t, y, rails, a)`,
    `rail_input_outputs(t, y, rails, a)` and `wheelset_positions(t, a)`; `output` names
    the output (flattened); its assembled arrays hold `speed` and `initial_position` (the
    car body centre's track position at t = 0). Differentiable with respect to every array
    in `system`.
    """
    kind = type(system)
    for name in ("rail_input_field", "rail_input_outputs", "wheelset_positions"):
        if not hasattr(kind, name):
            raise ValueError(f"{kind.__name__} has no {name}: it takes no rail inputs")
    system = eqx.tree_at(lambda s: s.irregularity, system, NoTrackIrregularity())
    system = system.checked()
    a = system.assemble()
    y0 = system.initial_state(a)
    t = jnp.asarray(time, dtype=float)
    positions = kind.wheelset_positions(t, a)
    rails = jnp.zeros((positions.shape[0], 4))

    def out(y, r):
        values = kind.rail_input_outputs(t, y, r, a)
        if output not in values:
            raise ValueError(f"unknown output {output!r}; the system offers {sorted(values)}")
        return values[output]

    shape = jax.eval_shape(out, y0, rails).shape
    field = lambda y, r: kind.rail_input_field(t, y, r, a)  # noqa: E731
    flat = lambda y, r: out(y, r).reshape(-1)  # noqa: E731
    speed = jnp.asarray(a.speed, dtype=float)
    return RailInputModel(
        A=jax.jacfwd(field, argnums=0)(y0, rails),
        B=jax.jacfwd(field, argnums=1)(y0, rails),
        C=jax.jacfwd(flat, argnums=0)(y0, rails),
        D=jax.jacfwd(flat, argnums=1)(y0, rails),
        delays=(kind.wheelset_positions(0.0, a) - a.initial_position) / speed,
        speed=speed,
        state=y0,
        output_shape=tuple(shape),
    )


# --------------------------------------------------------------------------- track input


class RailSpectra(eqx.Module):
    """Independent random track components and the rails they move.

    - `spectra`: one `AbstractTrackSpectrum` per component (m²/(rad/m)).
    - `mixing`: (c, 4) how a unit of each component moves `[y_L, y_R, z_L, z_R]`.
    - `wavelength_band`: (shortest, longest) realised wavelengths (m); the input is zero
      outside (as `RandomTrackIrregularity` over the same band).
    - `names`: the components' names (static).
    Build with `RailSpectra.left_rail` (thesis cases) or `RailSpectra.both_rails`.
    """

    spectra: tuple[AbstractTrackSpectrum, ...]
    mixing: Float[Array, "c 4"]
    wavelength_band: Float[Array, " 2"]
    names: tuple[str, ...] = eqx.field(static=True)

    def __check_init__(self):
        if len(self.spectra) == 0 or len(self.spectra) != len(self.names):
            raise ValueError("spectra and names must be non-empty and of equal length")
        for psd in self.spectra:
            if not isinstance(psd, AbstractTrackSpectrum):
                raise ValueError("spectra must be AbstractTrackSpectrum instances")
        if is_concrete(self.wavelength_band):
            lo, hi = (float(v) for v in np.asarray(self.wavelength_band))
            if not (np.isfinite(hi) and 0.0 < lo < hi):
                raise ValueError(
                    f"wavelength_band must satisfy 0 < shortest < longest (m), got {lo, hi}"
                )

    @classmethod
    def left_rail(
        cls,
        psd_vertical: AbstractTrackSpectrum | None,
        psd_lateral: AbstractTrackSpectrum | None,
        wavelength_band: tuple[float, float],
    ) -> "RailSpectra":
        """Vertical profile on `z_L` and alignment on `y_L`, right rail perfect (thesis
        §6.2.1; `RandomTrackIrregularity(..., rails="left")`). None leaves one out:
        thesis case 1 is vertical only, case 2 lateral only, case 3 both."""
        spectra, rows, names = [], [], []
        if psd_vertical is not None:
            spectra.append(psd_vertical)
            rows.append([0.0, 0.0, 1.0, 0.0])
            names.append("vertical")
        if psd_lateral is not None:
            spectra.append(psd_lateral)
            rows.append([1.0, 0.0, 0.0, 0.0])
            names.append("alignment")
        return cls(
            tuple(spectra), jnp.asarray(rows), jnp.asarray(wavelength_band, float), tuple(names)
        )

    @classmethod
    def both_rails(
        cls,
        psd_vertical: AbstractTrackSpectrum,
        psd_lateral: AbstractTrackSpectrum,
        psd_cross_level: AbstractTrackSpectrum,
        psd_gauge: AbstractTrackSpectrum,
        wavelength_band: tuple[float, float],
    ) -> "RailSpectra":
        """All four EN 13848 components: `z_{L,R} = z_v ∓ c/2`, `y_{L,R} = y_a ∓ g/2`
        (`RandomTrackIrregularity(..., rails="both")`)."""
        rows = [
            [0.0, 0.0, 1.0, 1.0],
            [1.0, 1.0, 0.0, 0.0],
            [0.0, 0.0, -0.5, 0.5],
            [-0.5, 0.5, 0.0, 0.0],
        ]
        return cls(
            (psd_vertical, psd_lateral, psd_cross_level, psd_gauge),
            jnp.asarray(rows),
            jnp.asarray(wavelength_band, float),
            ("vertical", "alignment", "cross_level", "gauge"),
        )

    def temporal(self, frequency_hz, speed) -> Float[Array, "c f"]:
        """`G_c(f) = S_c(2πf/V) 2π/V` (m²/Hz, one-sided) inside the band, else 0."""
        f = jnp.asarray(frequency_hz, dtype=float)
        omega = 2.0 * jnp.pi * f / speed
        lo, hi = 2.0 * jnp.pi / self.wavelength_band[1], 2.0 * jnp.pi / self.wavelength_band[0]
        inside = (omega >= lo) & (omega <= hi)
        safe = jnp.where(inside, omega, lo)
        return jnp.stack(
            [jnp.where(inside, psd(safe) * 2.0 * jnp.pi / speed, 0.0) for psd in self.spectra]
        )


def comfort_frequency_grid(
    frequency_step: float = DEFAULT_FREQUENCY_STEP, max_frequency: float = DEFAULT_MAX_FREQUENCY
) -> np.ndarray:
    """The uniform grid `f_k = k Δf`, k = 0 … n, `n = ⌈f_max/Δf⌉` (Hz). The autocovariance's
    lags are then `1/(8 n Δf)` apart, and the 5-s block must be a whole number of them
    (`40 n Δf` an integer: checked)."""
    check_positive(frequency_step, "frequency_step")
    check_positive(max_frequency, "max_frequency")
    n = int(math.ceil(max_frequency / frequency_step - 1e-9))
    lags = BLOCK_DURATION_S * 8 * n * frequency_step
    if abs(lags - round(lags)) > 1e-6:
        raise ValueError(
            f"frequency_step {frequency_step} Hz up to {max_frequency} Hz puts the "
            f"{BLOCK_DURATION_S:g}-s block between two lags of the autocovariance "
            f"({lags:.3f} lags): pick a step with {BLOCK_DURATION_S:g} × 8 × n × step whole"
        )
    return frequency_step * np.arange(n + 1)


# --------------------------------------------------------------------------- transfer


def _modal(A):
    values, vectors = jnp.linalg.eig(A)
    return values, vectors, jnp.linalg.inv(vectors)


def _phases(omega, delays):
    return jnp.exp(1j * omega[:, None] * delays[None, :])  # (F, w)


def _stacked(x):
    """`[Re x | Im x]`, (n, 2K), of a complex array `x` (n, …) flattened after axis 0."""
    x = x.reshape(x.shape[0], -1)
    return jnp.concatenate([x.real, x.imag], axis=1)


def _times(a, stacked):
    """`a x` (m, K) for complex `a` (m, n) and complex `x` held as `_stacked(x)`.

    One real product `[Re a; Im a] [Re x | Im x]` gives the four real blocks; its transpose
    in reverse mode is one real product too. On the CPU this is faster than complex `@` or
    `einsum`, whose transposes also copy the operands into batched layouts.
    """
    m, k = a.shape[0], stacked.shape[1] // 2
    p = jnp.concatenate([a.real, a.imag], axis=0) @ stacked
    return jax.lax.complex(p[:m, :k] - p[m:, k:], p[:m, k:] + p[m:, :k])


def _modal_response(A, B, C, D, delays, omega):
    """The modal response `y` (n, F, c), stacked, with what the derivative reuses; `H`
    (p, F, c)."""
    lam, vec, inv = _modal(A)
    phase = _phases(omega, delays)
    modal_b = jnp.einsum("kn,nwc->kwc", inv, B + 0j)
    denom = 1j * omega[None, :] - lam[:, None]  # (n, F)
    y = jnp.einsum("fw,kwc->kfc", phase, modal_b) / denom[:, :, None]
    ys, cv = _stacked(y), C @ vec
    h = _times(cv, ys).reshape(-1, *y.shape[1:]) + jnp.einsum("fw,pwc->pfc", phase, D + 0j)
    return (vec, inv, phase, modal_b, denom, ys, cv), h


@jax.custom_jvp
def _transfer(A, B, C, D, delays, omega):
    """`H(ω)` (F, p, c) for `B` (n, w, c), `D` (p, w, c): `C R Σ_w e^{jωτ_w} B_w + …`."""
    return jnp.transpose(_modal_response(A, B, C, D, delays, omega)[1], (1, 0, 2))


@_transfer.defjvp
def _transfer_jvp(primals, tangents):
    A, B, C, D, delays, omega = primals
    dA, dB, dC, dD, dtau, _ = tangents
    (vec, inv, phase, modal_b, denom, ys, cv), h = _modal_response(*primals)
    n, f = denom.shape
    c = B.shape[-1]
    # dH = C V [(V⁻¹ dA V) y + V⁻¹ dB̃] / (jω − λ) + dC V y + dD̃, dB̃ including dτ
    dphase = phase * (1j * omega[:, None]) * dtau[None, :]
    g = inv @ (dA + 0j) @ vec
    d_modal_b = jnp.einsum("kn,nwc->kwc", inv, dB + 0j)
    dnum = jnp.einsum("fw,kwc->kfc", phase, d_modal_b) + jnp.einsum("fw,kwc->kfc", dphase, modal_b)
    dy = (_times(g, ys).reshape(n, f, c) + dnum) / denom[:, :, None]
    dh = (_times(cv, _stacked(dy)) + _times((dC + 0j) @ vec, ys)).reshape(-1, f, c)
    dh = dh + jnp.einsum("fw,pwc->pfc", phase, dD + 0j) + jnp.einsum("fw,pwc->pfc", dphase, D + 0j)
    return jnp.transpose(h, (1, 0, 2)), jnp.transpose(dh, (1, 0, 2))


def frequency_response(
    model: RailInputModel,
    frequency_hz: Float[ArrayLike, " f"],
    mixing: Float[ArrayLike, "c 4"] | None = None,
) -> Complex[Array, "f p c"]:
    """`H(f)` from track components to the outputs, wheelbase delays included.

    `mixing` (c, 4) maps components to `[y_L, y_R, z_L, z_R]` (default: the identity, i.e.
    `c` = the four rail components of every wheelset moved together, as one track point
    passes under all wheelsets). Units: output unit per metre of irregularity.
    """
    f = jnp.asarray(frequency_hz, dtype=float)
    m = jnp.eye(4) if mixing is None else jnp.asarray(mixing, dtype=float)
    b = jnp.einsum("nwr,cr->nwc", model.B, m)
    d = jnp.einsum("pwr,cr->pwc", model.D, m)
    return _transfer(model.A, b, model.C, d, model.delays, 2.0 * jnp.pi * f)


def excited_window(
    spectra: RailSpectra, frequency_hz: Float[ArrayLike, " f"], speeds: Float[ArrayLike, "..."]
) -> tuple[int, int]:
    """`(i0, i1)`: the slice of the ascending grid `frequency_hz` outside which the track
    input `spectra.temporal` is zero at every one of `speeds` (m/s): the band's
    `V/λ_longest … V/λ_shortest`, one grid point added at each end. For
    `floor_acceleration_psd(..., window=...)`; needs a concrete band and speeds."""
    if not (is_concrete(spectra.wavelength_band) and is_concrete(speeds)):
        raise ValueError("excited_window needs concrete speeds and wavelength_band")
    f = np.asarray(frequency_hz, dtype=float)
    v = np.atleast_1d(np.asarray(speeds, dtype=float))
    shortest, longest = np.asarray(spectra.wavelength_band, dtype=float)
    i0 = int(np.searchsorted(f, v.min() / longest, side="left")) - 1
    i1 = int(np.searchsorted(f, v.max() / shortest, side="right")) + 1
    return max(i0, 0), min(i1, f.size)


def floor_acceleration_psd(
    model: RailInputModel,
    spectra: RailSpectra,
    frequency_hz: Float[ArrayLike, " f"],
    per_component: bool = False,
    window: tuple[int, int] | None = None,
) -> Float[Array, "f p"] | Float[Array, "c f p"]:
    """One-sided PSD of every output at `frequency_hz` (output unit² / Hz), the sum over
    the independent components `Σ_c |H_pc|² G_c(f)`; with `per_component` each term
    `|H_pc|² G_c` separately, `(c, f, p)` in the order of `spectra.names`.

    `window = (i0, i1)` (static, e.g. from `excited_window`) evaluates the transfer
    functions on `frequency_hz[i0:i1]` only, the PSD being zero where the track input is;
    an input that is not zero outside the window is an error (`eqx.error_if`).
    """
    f = jnp.asarray(frequency_hz, dtype=float)
    g = spectra.temporal(f, model.speed)  # (c, F)
    i0, i1 = (0, f.shape[0]) if window is None else window
    h = frequency_response(model, f[i0:i1], spectra.mixing)
    terms = jnp.einsum("fpc,cf->cfp", h.real**2 + h.imag**2, g[:, i0:i1])
    if window is not None:
        terms = jnp.pad(terms, ((0, 0), (i0, f.shape[0] - i1), (0, 0)))
        outside = jnp.any(g[:, :i0] != 0.0) | jnp.any(g[:, i1:] != 0.0)
        terms = eqx.error_if(
            terms,
            outside,
            "floor_acceleration_psd: the track input is not zero outside `window` "
            "(speed or wavelength band changed since the window was chosen)",
        )
    return terms if per_component else jnp.sum(terms, axis=0)


# --------------------------------------------------------------------------- N_MV


class FrequencyComfort(eqx.Module):
    """Frequency-domain mean comfort of every output point (leading axes: the points).

    - `nmv`: `N_MV` from the 95th percentiles (module docstring), dimensionless.
    - `nmv_rms`: `6 √Σσ²`, from the plain r.m.s. values.
    - `rms`: (…, 3) weighted r.m.s. `σ` per axis x, y, z (m/s²); `p95`: (…, 3) `a_P95`;
      `dof`: (…, 3) `ν` of the 5-s mean squares.
    - `growth_rate`: largest Re λ of `A` (1/s), > 0: unstable, results meaningless.
    """

    nmv: Float[Array, "..."]
    nmv_rms: Float[Array, "..."]
    rms: Float[Array, "... 3"]
    p95: Float[Array, "... 3"]
    dof: Float[Array, "... 3"]
    growth_rate: Float[Array, ""]


def _safe_sqrt(x):
    """`√x` with a zero (not infinite) derivative where `x ≤ 0`."""
    positive = x > 0
    return jnp.where(positive, jnp.sqrt(jnp.where(positive, x, 1.0)), 0.0)


def _chi2_quantile_95(nu):
    """χ² quantile at 0.95 by Wilson & Hilferty (1931): `ν (1 − 2/(9ν) + z √(2/(9ν)))³`;
    relative error below 0.6 % for ν ≥ 3 and 0.1 % for ν ≥ 10 (against scipy, tests); the
    floor signals here have ν = 15–110."""
    c = 2.0 / (9.0 * nu)
    return nu * (1.0 - c + _Z95 * jnp.sqrt(c)) ** 3


def _block_statistics(psd, frequency_step, block):
    """`σ²` and `Var m` of 5-s mean squares from one-sided PSDs `psd` (…, F) on the grid
    `k Δf` (module docstring): `ρ(τ)` by one real FFT, zero-padded so that `τ` steps are
    `1/(8 f_max)`, then the trapezoidal rule for `(4/T) ∫₀ᵀ (1 − τ/T) ρ² dτ`."""
    n = psd.shape[-1]
    length = 8 * (n - 1)
    dtau = 1.0 / (length * frequency_step)
    steps = int(round(block / dtau))
    if abs(block / dtau - steps) > 1e-6:
        raise ValueError("the block length must be a whole number of lags (comfort_frequency_grid)")
    padded = jnp.concatenate([psd, jnp.zeros(psd.shape[:-1] + (length // 2 + 1 - n,))], -1)
    # Σ_k G_k cos(2π k Δf τ_m) Δf from irfft (G_0 = 0: the weightings vanish at 0 Hz)
    rho = jnp.fft.irfft(padded, n=length, axis=-1)[..., : steps + 1] * (length / 2) * frequency_step
    variance = rho[..., 0]
    tau = dtau * np.arange(steps + 1)
    weights = np.full(steps + 1, dtau)
    weights[[0, -1]] *= 0.5
    var_m = (4.0 / block) * jnp.sum((1.0 - tau / block) * rho**2 * weights, axis=-1)
    return variance, var_m


def mean_comfort_frequency_domain(
    model: RailInputModel,
    spectra: RailSpectra,
    frequency_hz: Float[ArrayLike, " f"] | None = None,
) -> FrequencyComfort:
    """Frequency-domain `N_MV` at every point of a 3-axis acceleration output (e.g. the
    floor, `output_shape` (points, 3), axes x, y, z) — module docstring. Differentiable.

    `frequency_hz` must be the uniform grid of `comfort_frequency_grid` (default).
    """
    if len(model.output_shape) < 1 or model.output_shape[-1] != 3:
        raise ValueError(f"the output must end in 3 axes (x, y, z), got {model.output_shape}")
    f = comfort_frequency_grid() if frequency_hz is None else np.asarray(frequency_hz, float)
    psd = floor_acceleration_psd(model, spectra, _checked_grid(f))  # (F, p)
    return comfort_from_psd(psd, model.output_shape, f, model.growth_rate())


def _checked_grid(f):
    f = np.asarray(f, dtype=float)
    step = float(f[1] - f[0]) if f.size > 1 else 0.0
    if f.ndim != 1 or f.size < 2 or f[0] != 0.0 or not np.allclose(np.diff(f), step, rtol=1e-9):
        raise ValueError("frequency_hz must be a uniform grid from 0 Hz (comfort_frequency_grid)")
    comfort_frequency_grid(step, float(f[-1]))  # the block on the lag grid
    return f


def comfort_from_psd(
    psd: Float[ArrayLike, "f p"],
    output_shape: tuple[int, ...],
    frequency_hz: Float[ArrayLike, " f"],
    growth_rate: Float[ArrayLike, ""] = -1.0,
) -> FrequencyComfort:
    """`mean_comfort_frequency_domain` from output PSDs `psd` (F, p) on the uniform grid
    `frequency_hz` (e.g. sums of `floor_acceleration_psd(..., per_component=True)` terms);
    `output_shape` ends in the 3 axes x, y, z; `growth_rate` is passed through (1/s)."""
    if len(output_shape) < 1 or output_shape[-1] != 3:
        raise ValueError(f"the output must end in 3 axes (x, y, z), got {output_shape}")
    f = _checked_grid(frequency_hz)
    step = float(f[1] - f[0])
    psd = jnp.asarray(psd, dtype=float).T.reshape(tuple(output_shape) + (f.size,))
    w2 = jnp.stack(
        [jnp.abs(weighting(name).frequency_response(f)) ** 2 for name in _AXIS_WEIGHTINGS]
    )  # (3, F)
    weighted = psd * w2
    variance, var_m = _block_statistics(weighted, step, BLOCK_DURATION_S)
    # a zero output (e.g. the lateral floor response to vertical-only track on a
    # symmetric vehicle) has no spread: ν is taken large there, so a_P95 = σ = 0
    positive = var_m > 0
    nu = jnp.where(positive, 2.0 * variance**2 / jnp.where(positive, var_m, 1.0), 1e12)
    ratio = _chi2_quantile_95(nu) / nu
    rms = _safe_sqrt(variance)
    p95 = rms * jnp.sqrt(ratio)
    return FrequencyComfort(
        nmv=6.0 * _safe_sqrt(jnp.sum(p95**2, axis=-1)),
        nmv_rms=6.0 * _safe_sqrt(jnp.sum(rms**2, axis=-1)),
        rms=rms,
        p95=p95,
        dof=nu,
        growth_rate=jnp.asarray(growth_rate, dtype=float),
    )


def nmv_spread(comfort: FrequencyComfort, n_blocks: int = 60) -> Float[Array, "..."]:
    """Standard deviation of `N_MV` estimated from `n_blocks` 5-s blocks (the standard's
    sixty), about `comfort.nmv`.

    Each axis's 95th percentile of `n` blocks has the large-sample spread of a sample
    quantile, `√(p(1 − p)/n) / f(a_P95)` (`f` the density of the 5-s r.m.s. value under the
    χ² model, `p` = 0.95); the three axes are taken independent and combined through
    `∂N_MV/∂a_i = 36 a_i / N_MV`. A spread for the comparison with one time-domain run.
    """
    nu, x = comfort.dof, comfort.p95
    live = comfort.rms > 0  # an axis without response has no spread
    sigma = jnp.where(live, comfort.rms, 1.0)
    # r = σ √(χ²_ν/ν): f_r(x) = f_χ²(ν x²/σ²) · 2 ν x / σ²
    u = nu * (x / sigma) ** 2
    density = jnp.exp(jax.scipy.stats.chi2.logpdf(u, nu)) * 2.0 * nu * x / sigma**2
    sd_axis = jnp.where(live, math.sqrt(0.95 * 0.05 / n_blocks) / jnp.where(live, density, 1.0), 0)
    grad = 36.0 * x / comfort.nmv[..., None]
    return _safe_sqrt(jnp.sum((grad * sd_axis) ** 2, axis=-1))
