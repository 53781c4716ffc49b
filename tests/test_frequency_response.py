"""Frequency-domain ride comfort (jaxrail.analysis._frequency_response) on the 50-DOF coach.

Checked against: a direct complex solve of the resolvent; the nonlinear time-domain
response to a single sine irregularity (amplitude and phase); the time-domain N_MV of
the linearised vehicle (exact first-order-hold discretisation, EN 12299 blocks and
percentile from `jaxrail.metrics`) on a random track; the exact double integral of the
5-s mean square's variance; scipy's χ² quantiles; a Monte Carlo of the 95th percentile of
sixty blocks; finite differences of the gradient.
"""

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
import pytest
import scipy.linalg
import scipy.stats

import jaxrail
from jaxrail import analysis as an
from jaxrail import metrics
from jaxrail.analysis._frequency_response import (
    _block_statistics,
    _chi2_quantile_95,
    _transfer,
)
from jaxrail.irregularities import AbstractTrackIrregularity
from jaxrail.presets import chapter6 as c6
from jaxrail.simulate import as_arrays
from jaxrail.system import ComfortVehicleOnTrack

SPEED = 300 / 3.6
model_of = eqx.filter_jit(an.rail_input_model)
comfort_of = eqx.filter_jit(an.mean_comfort_frequency_domain)


@pytest.fixture(scope="module")
def model():
    return model_of(as_arrays(c6.comfort_system(SPEED)))


class SineTrack(AbstractTrackIrregularity):
    """`amplitude · weights · sin(k s)` on the rails `[y_L, y_R, z_L, z_R]` (test input)."""

    amplitude: jax.Array
    wavenumber: jax.Array
    weights: jax.Array

    def __call__(self, s):
        s = jnp.asarray(s, dtype=float)
        return self.amplitude * jnp.sin(self.wavenumber * s)[..., None] * self.weights


# --------------------------------------------------------------------------- transfer


def test_transfer_matches_a_direct_solve(model):
    spectra = c6.rail_spectra("combined")
    f = np.array([0.3, 1.1, 4.6, 12.0, 40.0])
    h = np.asarray(an.frequency_response(model, f, spectra.mixing))
    A, B, C, D = (np.asarray(x) for x in (model.A, model.B, model.C, model.D))
    mix, tau = np.asarray(spectra.mixing), np.asarray(model.delays)
    for k, fk in enumerate(f):
        w = 2 * np.pi * fk
        phase = np.exp(1j * w * tau)
        b = np.einsum("nwr,cr,w->nc", B, mix, phase)
        d = np.einsum("pwr,cr,w->pc", D, mix, phase)
        direct = C @ np.linalg.solve(1j * w * np.eye(A.shape[0]) - A, b) + d
        # eigenvector basis of condition ~1e4: 1e-9 of the largest entry
        assert np.abs(h[k] - direct).max() < 1e-9 * np.abs(direct).max()


@pytest.mark.parametrize("frequency, rail", [(5.0, 2), (2.0, 0)])
def test_frequency_response_matches_a_sine_run(model, frequency, rail):
    # 0.1 mm sine on the left rail (vertical: z_L, lateral: y_L), the nonlinear model
    amplitude = 1e-4
    weights = np.zeros(4)
    weights[rail] = 1.0
    track = SineTrack(
        jnp.asarray(amplitude), jnp.asarray(2 * np.pi * frequency / SPEED), jnp.asarray(weights)
    )
    system = c6.comfort_system(SPEED, track)
    sim = jaxrail.simulate(
        system, 12.0, save_interval=1 / 256, outputs=["floor_acceleration"], rtol=1e-8,
        atol=1e-11, dt0=1e-5,
    )  # fmt: skip
    ts = np.asarray(sim.ts)
    late = ts > 7.0  # the slowest mode left (0.07 Hz, ζ = 0.68) has decayed to 1e-3
    w = 2 * np.pi * frequency
    basis = np.stack([np.cos(w * ts[late]), np.sin(w * ts[late])], axis=1)
    a = np.asarray(sim.outputs["floor_acceleration"])[late].reshape(late.sum(), -1)
    coef = np.linalg.lstsq(basis, a, rcond=None)[0]
    measured = (coef[1] + 1j * coef[0]) / amplitude  # a cos + b sin = Im((b + ja) e^{jωt})
    predicted = np.asarray(an.frequency_response(model, [frequency], weights[None]))[0, :, 0]
    scale = np.abs(predicted).max()
    # complex difference: amplitude and phase together; 1e-3 of the largest response
    # covers the start transient left at 7 s and the 0.1 mm amplitude's nonlinearity
    assert np.abs(measured - predicted).max() < 1e-3 * scale
    big = np.abs(predicted) > 0.1 * scale
    phase = np.angle(measured[big] / predicted[big])
    assert np.abs(phase).max() < 3e-3  # rad


# --------------------------------------------------------------------------- N_MV


def linear_time_domain(model, track, duration, rate=1024.0, out_every=4):
    """Floor accelerations of the linear model driven by `track`, first-order hold (the
    input linear between samples) discretised exactly by the matrix exponential."""
    A, B, C, D = (np.asarray(x, dtype=float) for x in (model.A, model.B, model.C, model.D))
    n, m = A.shape[0], B.shape[1] * B.shape[2]
    h = 1.0 / rate
    big = np.zeros((n + 2 * m, n + 2 * m))
    big[:n, :n], big[:n, n : n + m], big[n : n + m, n + m :] = A, B.reshape(n, m), np.eye(m)
    e = scipy.linalg.expm(big * h)
    phi, g0, g1 = e[:n, :n], e[:n, n : n + m], e[:n, n + m :]
    t = np.arange(int(duration * rate) + 1) * h
    x_w = np.asarray(model.delays) * float(model.speed)
    positions = float(model.speed) * t[:, None] + x_w[None, :]
    u = np.asarray(track(jnp.asarray(positions))).reshape(t.size, m)
    du = np.diff(u, axis=0) / h

    def step(x, inputs):
        u0, du0 = inputs
        return phi @ x + g0 @ u0 + g1 @ du0, x

    _, xs = jax.lax.scan(step, jnp.zeros(n), (jnp.asarray(u[:-1]), jnp.asarray(du)))
    xs, uk = np.asarray(xs)[::out_every], u[:-1][::out_every]
    out = xs @ C.T + uk @ D.reshape(C.shape[0], m).T
    return out.reshape(out.shape[0], *model.output_shape)


def test_time_domain_nmv_of_the_linear_model_matches(model):
    """Sixty 5-s blocks of one 300-s random run (after 10 s to settle) against the
    frequency-domain estimate. The run's N_MV is one draw of the 60-block estimator:
    it must lie within 3 standard deviations of it (`nmv_spread`, here 0.04–0.08 at the
    six points), the mean of its block r.m.s. values within 4 of theirs."""
    track, realisation = c6.sampled_track("combined", SPEED, 311.0, key=jax.random.PRNGKey(11))
    step = float(realisation.frequencies[1] - realisation.frequencies[0])
    band = (2 * np.pi / (float(realisation.frequencies[-1]) + 0.5 * step), c6.WAVELENGTH_BAND[1])
    fd = comfort_of(model, c6.rail_spectra("combined", band))
    floor = linear_time_domain(model, track, 310.0)[10 * 256 : 310 * 256]
    td = np.asarray(jaxrail.system.floor_mean_comfort(floor, 256.0))
    spread = np.asarray(an.nmv_spread(fd, 60))
    assert np.all(np.abs(td - np.asarray(fd.nmv)) < 3 * spread), (td, fd.nmv, spread)
    sigma, nu = np.asarray(fd.rms), np.asarray(fd.dof)
    for axis, name in enumerate(("Wd", "Wd", "Wb")):
        blocks = np.asarray(metrics.weighted_rms_blocks(floor[:, :, axis].T, 256.0, name))
        mean = blocks.mean(axis=-1)
        sd_mean = sigma[:, axis] / np.sqrt(2 * nu[:, axis]) / np.sqrt(60)
        assert np.all(np.abs(mean - sigma[:, axis]) < 4 * sd_mean), (axis, mean, sigma[:, axis])


def test_block_variance_matches_the_double_integral():
    # a resonance-like PSD on the default grid: Var m from the FFT against the exact
    # Σ_kl G_k G_l Δf² [sinc²((f_k − f_l)T) + sinc²((f_k + f_l)T)] of the same spectrum
    f = an.comfort_frequency_grid(0.05, 40.0)
    g = 1e-3 / (1 + ((f - 4.0) / 0.8) ** 2) * (f > 0)
    variance, var_m = (float(x) for x in _block_statistics(jnp.asarray(g), 0.05, 5.0))
    df, T = 0.05, 5.0
    k = np.sinc((f[:, None] - f[None, :]) * T) ** 2 + np.sinc((f[:, None] + f[None, :]) * T) ** 2
    exact = g @ k @ g * df**2
    np.testing.assert_allclose(variance, g.sum() * df, rtol=1e-12)
    np.testing.assert_allclose(var_m, exact, rtol=1e-4)  # trapezoid in τ at 3 ms steps


def test_chi2_quantile_matches_scipy():
    nu = np.array([3.0, 5.0, 10.0, 30.0, 100.0, 1000.0])
    ours = np.asarray(_chi2_quantile_95(jnp.asarray(nu)))
    exact = scipy.stats.chi2.ppf(0.95, nu)
    np.testing.assert_allclose(ours, exact, rtol=6e-3)  # the docstring's bound for ν ≥ 3
    np.testing.assert_allclose(ours[2:], exact[2:], rtol=1e-3)  # and for ν ≥ 10


def test_nmv_spread_matches_a_monte_carlo():
    sigma = np.array([0.03, 0.18, 0.43])
    nu = np.array([60.0, 20.0, 90.0])
    p95 = sigma * np.sqrt(scipy.stats.chi2.ppf(0.95, nu) / nu)
    comfort = an.FrequencyComfort(
        nmv=jnp.asarray(6 * np.sqrt(np.sum(p95**2))),
        nmv_rms=jnp.asarray(6 * np.sqrt(np.sum(sigma**2))),
        rms=jnp.asarray(sigma),
        p95=jnp.asarray(p95),
        dof=jnp.asarray(nu),
        growth_rate=jnp.asarray(-1.0),
    )
    rng = np.random.default_rng(5)
    blocks = sigma * np.sqrt(rng.chisquare(nu, size=(20000, 60, 3)) / nu)
    draws = 6 * np.sqrt(np.sum(np.percentile(blocks, 95, axis=1) ** 2, axis=-1))
    # the large-sample quantile formula at n = 60: within 15 % of the sampled spread
    np.testing.assert_allclose(float(an.nmv_spread(comfort, 60)), draws.std(), rtol=0.15)
    # and the estimator is centred on the population value to a fraction of its spread
    assert abs(draws.mean() - float(comfort.nmv)) < 0.5 * draws.std()


def test_excited_window_skips_only_zero_input(model):
    # the windowed PSD is the full one (zero outside the band's V/λ range), and a speed
    # outside the window chosen for it is an error, not a silently truncated PSD
    spectra = c6.rail_spectra("combined")
    grid = an.comfort_frequency_grid()
    i0, i1 = an.excited_window(spectra, grid, [float(model.speed)])
    lo, hi = float(model.speed) / 300.0, float(model.speed) / 1.5
    assert grid[i0] < lo <= grid[i0 + 1] and grid[i1 - 2] <= hi < grid[i1 - 1]
    full = jax.jit(lambda m: an.floor_acceleration_psd(m, spectra, grid, True))(model)
    windowed = jax.jit(lambda m: an.floor_acceleration_psd(m, spectra, grid, True, window=(i0, i1)))
    full = np.asarray(full)
    # zeros outside exactly; inside, round-off of differently blocked matrix products
    np.testing.assert_allclose(
        np.asarray(windowed(model)), full, rtol=1e-9, atol=1e-14 * full.max()
    )
    assert not np.any(full[:, :i0]) and not np.any(full[:, i1:])
    faster = eqx.tree_at(lambda m: m.speed, model, model.speed * 1.2)
    with pytest.raises(Exception, match="not zero outside"):
        jax.block_until_ready(windowed(faster))


def test_transfer_derivative_matches_finite_differences():
    # the written-out derivative of H (custom_jvp) on a small stable system with two
    # close eigenvalues, forward and reverse mode, against central differences
    rng = np.random.default_rng(8)
    n, w, c, p = 6, 3, 2, 4
    a = rng.normal(size=(n, n)) - 3.0 * np.eye(n)
    a[0, 1], a[1, 0], a[0, 0], a[1, 1] = 0.0, 0.0, -1.0, -1.0 - 1e-7  # near-repeated
    args = [a, rng.normal(size=(n, w, c)), rng.normal(size=(p, n)), rng.normal(size=(p, w, c))]
    args.append(np.array([0.12, 0.09, -0.1]))
    omega = jnp.asarray(2 * np.pi * np.array([0.5, 1.7, 6.0]))

    def power(*xs):
        h = _transfer(*xs, omega)
        return jnp.sum(h.real**2 + 0.3 * h.imag**2 + 0.1 * h.real * h.imag)

    grads = jax.grad(power, argnums=(0, 1, 2, 3, 4))(*(jnp.asarray(x) for x in args))
    for k, x in enumerate(args):
        direction = rng.normal(size=x.shape)
        eps = 1e-6
        plus = [jnp.asarray(v + eps * direction if i == k else v) for i, v in enumerate(args)]
        minus = [jnp.asarray(v - eps * direction if i == k else v) for i, v in enumerate(args)]
        fd = (float(power(*plus)) - float(power(*minus))) / (2 * eps)
        reverse = float(np.sum(np.asarray(grads[k]) * direction))
        tangents = [
            jnp.asarray(direction if i == k else np.zeros_like(v)) for i, v in enumerate(args)
        ]
        forward = float(jax.jvp(power, [jnp.asarray(v) for v in args], tangents)[1])
        np.testing.assert_allclose(reverse, fd, rtol=1e-6)  # O(eps²) and round-off
        np.testing.assert_allclose(forward, fd, rtol=1e-6)


@pytest.mark.slow
def test_nmv_gradient_matches_finite_differences():
    spectra = c6.rail_spectra("combined")

    def front_left(k_sz, k_sy):
        vehicle = c6.comfort_vehicle(k_secondary_z=k_sz, k_secondary_y=k_sy)
        m = an.rail_input_model(c6.comfort_system(SPEED, vehicle=vehicle))
        return an.mean_comfort_frequency_domain(m, spectra).nmv[0]

    k = jnp.asarray([c6.K_SECONDARY[2], c6.K_SECONDARY[1]])
    grad = np.asarray(jax.jit(jax.grad(lambda k: front_left(k[0], k[1])))(k))
    value = jax.jit(front_left)
    h = 1e-4 * np.asarray(k)
    fd = [
        (float(value(k[0] + h[0], k[1])) - float(value(k[0] - h[0], k[1]))) / (2 * h[0]),
        (float(value(k[0], k[1] + h[1])) - float(value(k[0], k[1] - h[1]))) / (2 * h[1]),
    ]
    np.testing.assert_allclose(grad, fd, rtol=1e-5)  # central differences, O(h²) ≈ 1e-8


# --------------------------------------------------------------------------- checks


def test_table_creep_coefficients_make_the_coach_hunt():
    # the reason for Kalker's coefficients in presets.chapter6: with Table 5.2's the
    # linearised coach is unstable at 300 km/h, and the frequency path says so
    system = eqx.tree_at(
        lambda s: s.creep_coefficients, c6.comfort_system(SPEED), c6.c5.creep_coefficients()
    )
    assert float(model_of(as_arrays(system)).growth_rate()) > 0
    assert float(model_of(as_arrays(c6.comfort_system(SPEED))).growth_rate()) < 0


def test_bad_frequency_inputs_are_refused(model):
    spectra = c6.rail_spectra("vertical")
    with pytest.raises(ValueError, match="uniform grid from 0 Hz"):
        an.mean_comfort_frequency_domain(model, spectra, np.geomspace(0.1, 50, 100))
    with pytest.raises(ValueError, match="between two lags"):
        an.comfort_frequency_grid(0.03)
    with pytest.raises(ValueError, match="wavelength_band"):
        an.RailSpectra.left_rail(None, jaxrail.irregularities.FRAClass(6, "alignment"), (5, 1))
    other = an.RailInputModel(
        model.A, model.B, model.C, model.D, model.delays, model.speed, model.state, (4, 2)
    )
    with pytest.raises(ValueError, match="3 axes"):
        an.mean_comfort_frequency_domain(other, spectra)
    with pytest.raises(ValueError, match="unknown output"):
        model_of(as_arrays(c6.comfort_system(SPEED)), output="nonsense")
    hunting = jaxrail.presets.chapter5.hunting_system(SPEED)
    with pytest.raises(ValueError, match="takes no rail inputs"):
        an.rail_input_model(hunting)
    assert ComfortVehicleOnTrack.rail_input_field is not None
