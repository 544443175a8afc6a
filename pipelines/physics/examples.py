"""Built-in example models (used by ``acgpr bench`` and the tests)."""

from __future__ import annotations

from .model import Box, Cylinder, Material, Model, Receiver, Source, Waveform


def cylinder_bscan_2d() -> Model:
    """gprMax's classic 2-D B-scan model: a PEC cylinder (r = 10 mm, axis at 0.12, 0.08 m)
    in an eps_r = 6 half-space, Ricker 1.5 GHz, 2 mm cells, 3 ns, Tx-Rx offset 40 mm,
    2 mm steps (run with 60 traces)."""
    m = Model(domain=(0.240, 0.210), cell=(0.002, 0.002), time_window=3e-9,
              title="B-scan from a metal cylinder buried in a dielectric half-space")
    m.materials["half_space"] = Material("half_space", 6.0, 0.0)
    m.waveforms["my_ricker"] = Waveform("ricker", 1.0, 1.5e9, "my_ricker")
    m.sources.append(Source(0.040, 0.170, "my_ricker"))
    m.receivers.append(Receiver(0.080, 0.170))
    m.src_step = (0.002, 0.0)
    m.rx_step = (0.002, 0.0)
    m.geometry += [Box(0.0, 0.0, 0.240, 0.170, "half_space"), Cylinder(0.120, 0.080, 0.010, "pec")]
    return m
