"""The engine against theory: exact 2-D line-source propagation in lossless, lossy and
Debye media, and the PML's reflection against a domain large enough to have none."""

import numpy as np
from scipy.special import hankel2

from pipelines.physics.constants import C0, EPS0
from pipelines.physics.model import Box, DebyePole, Material, Model, Receiver, Source, Waveform
from pipelines.physics.simulate import simulate

DX = 0.002
R1, R2 = 0.06, 0.14  # receiver distances from the line source, m


def _homogeneous(material: Material, time_window: float, size: float = 0.6) -> Model:
    m = Model(domain=(size, size), cell=(DX, DX), time_window=time_window, title=material.name)
    m.materials[material.name] = material
    m.waveforms["w"] = Waveform("ricker", 1.0, 1e9, "w")
    c = size / 2
    m.sources.append(Source(c, c, "w"))
    m.receivers.append(Receiver(c + R1, c))
    m.rx_step = (R2 - R1, 0.0)  # trace 2 is the receiver at R2
    m.geometry.append(Box(0, 0, size, size, material.name))
    return m


def _transfer(material: Material, eps_complex):
    """Measured and exact spectral ratio E(R2)/E(R1) over 0.6-1.4 GHz."""
    res = simulate(_homogeneous(material, 7e-9), n_traces=2)
    n = 1 << 14
    f = np.fft.rfftfreq(n, res.dt)
    s1, s2 = (np.fft.rfft(res.traces[k].astype(np.float64), n) for k in (0, 1))
    band = (f > 0.6e9) & (f < 1.4e9)
    measured = s2[band] / s1[band]
    k = 2 * np.pi * f[band] / C0 * np.sqrt(eps_complex(f[band]))
    exact = hankel2(0, k * R2) / hankel2(0, k * R1)
    return measured, exact


def test_lossless_medium_matches_the_2d_greens_function():
    measured, exact = _transfer(Material("eps4", 4.0, 0.0), lambda f: 4.0 + 0j)
    np.testing.assert_allclose(np.abs(measured), np.abs(exact), rtol=0.02)
    assert np.abs(np.angle(measured / exact)).max() < 0.03  # arrival time right within 0.5%


def test_lossy_medium_attenuates_as_theory_says():
    sigma = 0.05
    measured, exact = _transfer(Material("lossy", 4.0, sigma),
                                lambda f: 4.0 - 1j * sigma / (2 * np.pi * f * EPS0))
    np.testing.assert_allclose(np.abs(measured), np.abs(exact), rtol=0.03)
    assert np.abs(np.angle(measured / exact)).max() < 0.03
    lossless, _ = _transfer(Material("eps4", 4.0, 0.0), lambda f: 4.0 + 0j)
    assert np.all(np.abs(measured) < 0.8 * np.abs(lossless))  # exp(-alpha dr) ~ 0.69


def test_debye_medium_disperses_and_attenuates_as_theory_says():
    eps_inf, delta, tau = 4.0, 6.0, 1e-10
    deb = Material("debye", eps_inf, 0.0, (DebyePole(delta, tau),))
    measured, exact = _transfer(deb, lambda f: eps_inf + delta / (1 + 2j * np.pi * f * tau))
    np.testing.assert_allclose(np.abs(measured), np.abs(exact), rtol=0.03)
    assert np.abs(np.angle(measured / exact)).max() < 0.03


def test_pml_reflection_below_minus_40_db():
    """Same source/receiver near the PML of a small domain and in the middle of a large one;
    their difference in the window is the PML's reflection."""
    window = 3e-9

    def model(size, offset):
        m = Model(domain=(size, size), cell=(DX, DX), time_window=window, title="pml")
        m.waveforms["w"] = Waveform("ricker", 1.0, 1.5e9, "w")
        m.sources.append(Source(offset + 0.06, offset + 0.06, "w"))
        m.receivers.append(Receiver(offset + 0.04, offset + 0.04))
        return m

    small = simulate(model(0.12, 0.0)).traces[0]
    large = simulate(model(0.72, 0.30)).traces[0]  # boundary > 0.3 m away: no echo in 3 ns
    reflection_db = 20 * np.log10(np.abs(small - large).max() / np.abs(large).max())
    assert reflection_db < -40, f"PML reflection {reflection_db:.1f} dB"
