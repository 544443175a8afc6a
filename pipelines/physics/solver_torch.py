"""The batched 2-D TMz time loop in PyTorch (CPU or CUDA).

All traces of a batch advance together: fields are (B, nx+1, ny+1) float32 tensors; the
coefficients of each trace's model are gathered once. Order within an iteration (gprMax):
record receivers, update H, H-PML, update E (Debye part A), E-PML, source, Debye part B.
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np
import torch

from .compiled import CompiledModel, TraceSet
from .pml import oriented, slab_regions


def _stack(arrays: list[np.ndarray], index: np.ndarray, device) -> torch.Tensor:
    """Per-trace copy of per-model arrays; a single model is broadcast, not copied."""
    if len(arrays) == 1:
        return torch.as_tensor(arrays[0], device=device)[None]
    return torch.as_tensor(np.stack(arrays), device=device)[torch.as_tensor(index, device=device)]


def run_torch(models: list[CompiledModel], traces: TraceSet, device: str = "cpu") -> dict[str, np.ndarray]:
    """Run the traces; returns Ez, Hx, Hy at the receivers, float32 (B, iterations).

    The float mode is left as the process has it: subnormals are not flushed. Flushing with
    ``torch.set_flush_denormal`` sets only the calling thread, while the OpenMP pool's threads
    keep the mode of the thread that created them, so a run's low bits would depend on what the
    process ran before (docs/robustness.md, "The torch CPU backend's float mode"); not flushing
    cost nothing measurable on a quick-preset scene or a 60 ns cylinder model."""
    return _run_torch(models, traces, torch.device(device))


def _run_torch(models: list[CompiledModel], traces: TraceSet, dev) -> dict[str, np.ndarray]:
    cm0 = models[0]
    nx, ny, n_iter = cm0.nx, cm0.ny, cm0.iterations
    B = len(traces.model_index)
    f32 = torch.float32

    ez = torch.zeros((B, nx + 1, ny + 1), dtype=f32, device=dev)
    hx = torch.zeros_like(ez)
    hy = torch.zeros_like(ez)
    idx = traces.model_index
    inner = (slice(None), slice(1, nx), slice(1, ny))
    ca = _stack([m.coeffs.ca for m in models], idx, dev)[inner]
    cbx = _stack([m.coeffs.cbx for m in models], idx, dev)[inner]
    cby = _stack([m.coeffs.cby for m in models], idx, dev)[inner]
    cb_full = _stack([m.coeffs.cb for m in models], idx, dev)
    dbx, dby, db = cm0.coeffs.dbx, cm0.coeffs.dby, cm0.coeffs.db
    debye = _debye_state(models, idx, dev, ez[inner].shape, cb_full[inner])
    slabs = _pml_slabs(models, idx, dev, ez, cb_full)

    b_ar = torch.arange(B, device=dev)
    sx = torch.as_tensor(traces.src[:, 0], device=dev)
    sy = torch.as_tensor(traces.src[:, 1], device=dev)
    rx = torch.as_tensor(traces.rx[:, 0], device=dev)
    ry = torch.as_tensor(traces.rx[:, 1], device=dev)
    src_vals = torch.as_tensor(traces.src_values.T.copy(), device=dev)  # (iterations, B)
    out = torch.zeros((3, n_iter, B), dtype=f32, device=dev)
    inv_dx = float(np.float32(1.0 / cm0.dx))
    inv_dy = float(np.float32(1.0 / cm0.dy))

    for n in range(n_iter):
        out[0, n] = ez[b_ar, rx, ry]
        out[1, n] = hx[b_ar, rx, ry]
        out[2, n] = hy[b_ar, rx, ry]
        hx[:, :, :-1] -= dby * (ez[:, :, 1:] - ez[:, :, :-1])
        hy[:, :-1, :] += dbx * (ez[:, 1:, :] - ez[:, :-1, :])
        _update_h_pml(ez, hx, hy, db, slabs, inv_dx, inv_dy)
        ez_in = ez[inner]
        _update_e(ez_in, hx, hy, ca, cbx, cby, nx, ny, debye)
        _update_e_pml(ez, hx, hy, slabs, inv_dx, inv_dy)
        ez[b_ar, sx, sy] -= src_vals[n]
        if debye is not None:  # Debye part B
            for p in range(len(debye.eqt)):
                debye.tz[p].sub_(debye.zt[p] * ez_in)

    res = out.cpu().numpy()
    return {"Ez": res[0].T.copy(), "Hx": res[1].T.copy(), "Hy": res[2].T.copy()}


class _Debye(NamedTuple):
    """The Debye poles' state of a dispersive batch: per pole p the relaxation factors
    ``eqt[p]`` and ``e0eqt2[p]`` (shared by the batch), ``zt`` (P, B or 1, nx-1, ny-1), the
    auxiliary field ``tz`` (P, B, nx-1, ny-1) and the inner cells' E coefficient ``cb_in``."""

    eqt: list[float]
    e0eqt2: list[float]
    zt: torch.Tensor
    tz: torch.Tensor
    cb_in: torch.Tensor


def _debye_state(models: list[CompiledModel], idx: np.ndarray, dev, inner_shape: torch.Size,
                 cb_in: torch.Tensor) -> _Debye | None:
    """The batch's Debye state (zero auxiliary field), or None when no model is dispersive;
    a ValueError when the models' relaxation times differ."""
    if not any(m.coeffs.dispersive for m in models):
        return None
    cm0 = models[0]
    if len({tuple(m.coeffs.eqt.tolist()) for m in models}) != 1:
        raise ValueError("models batched together must share their Debye relaxation times")
    eqt = [float(v) for v in cm0.coeffs.eqt]
    e0eqt2 = [float(v) for v in cm0.coeffs.e0eqt2]
    zt = _stack([m.coeffs.zt for m in models], idx, dev)[(slice(None), slice(None), slice(1, cm0.nx), slice(1, cm0.ny))]
    tz = torch.zeros((len(eqt),) + inner_shape, dtype=torch.float32, device=dev)
    zt = zt.transpose(0, 1)  # (P, B or 1, nx-1, ny-1)
    return _Debye(eqt, e0eqt2, zt, tz, cb_in)


def _pml_slabs(models: list[CompiledModel], idx: np.ndarray, dev, ez: torch.Tensor,
               cb_full: torch.Tensor) -> list[tuple]:
    """Per PML slab: (along x, E region, H region, the E and H recursion coefficients
    (ra1, rb, re, rf, each broadcastable over the region), cb over the E region, the zero
    auxiliary fields phi_e and phi_h)."""
    cm0 = models[0]
    nx, ny = cm0.nx, cm0.ny
    slabs = []
    for k, slab in enumerate(cm0.slabs):
        e_sl, h_sl, t_sl, _, reverse = slab_regions(slab.side, slab.thickness, nx, ny)
        along_x = slab.side[0] == "x"
        shape = (-1, slab.thickness, 1) if along_x else (-1, 1, slab.thickness)
        parts = []
        for part in ("e", "h"):
            per_model = [np.stack(oriented(getattr(m.slabs[k], part), reverse)) for m in models]
            stacked = _stack(per_model, idx, dev)  # (B or 1, 4, T)
            parts.append([stacked[:, c].reshape(shape) for c in range(4)])
        e_region = (slice(None), e_sl, t_sl) if along_x else (slice(None), t_sl, e_sl)
        h_region = (slice(None), h_sl, t_sl) if along_x else (slice(None), t_sl, h_sl)
        phi_e = torch.zeros_like(ez[e_region])
        phi_h = torch.zeros_like(ez[h_region])
        slabs.append((along_x, e_region, h_region, parts[0], parts[1], cb_full[e_region], phi_e, phi_h))
    return slabs


def _update_h_pml(ez: torch.Tensor, hx: torch.Tensor, hy: torch.Tensor, db: float, slabs: list[tuple],
                  inv_dx: float, inv_dy: float) -> None:
    """The H-PML correction of every slab, in place (after the plain H update)."""
    for along_x, e_reg, h_reg, ce, chh, cb_slab, phi_e, phi_h in slabs:
        ra1, rb, re, rf = chh
        if along_x:
            i = h_reg[1]
            de = (ez[:, i.start + 1:i.stop + 1, h_reg[2]] - ez[:, i, h_reg[2]]) * inv_dx
            hy[h_reg] += db * (ra1 * de + rb * phi_h)
        else:
            j = h_reg[2]
            de = (ez[:, h_reg[1], j.start + 1:j.stop + 1] - ez[:, h_reg[1], j]) * inv_dy
            hx[h_reg] -= db * (ra1 * de + rb * phi_h)
        phi_h.mul_(re).sub_(rf * de)


def _update_e(ez_in: torch.Tensor, hx: torch.Tensor, hy: torch.Tensor, ca: torch.Tensor, cbx: torch.Tensor,
              cby: torch.Tensor, nx: int, ny: int, debye: _Debye | None) -> None:
    """The E update of the inner cells ``ez_in`` (a view of Ez), in place, with Debye part A."""
    if debye is not None:
        phi = sum(debye.e0eqt2[p] * debye.tz[p] for p in range(len(debye.eqt)))
        for p in range(len(debye.eqt)):
            debye.tz[p].mul_(debye.eqt[p]).add_(debye.zt[p] * ez_in)
    curl = cbx * (hy[:, 1:nx, 1:ny] - hy[:, 0:nx - 1, 1:ny]) - cby * (hx[:, 1:nx, 1:ny] - hx[:, 1:nx, 0:ny - 1])
    ez_in.mul_(ca).add_(curl)
    if debye is not None:
        ez_in.sub_(debye.cb_in * phi)


def _update_e_pml(ez: torch.Tensor, hx: torch.Tensor, hy: torch.Tensor, slabs: list[tuple], inv_dx: float,
                  inv_dy: float) -> None:
    """The E-PML correction of every slab, in place (after the E update)."""
    for along_x, e_reg, h_reg, ce, chh, cb_slab, phi_e, phi_h in slabs:
        ra1, rb, re, rf = ce
        if along_x:
            i = e_reg[1]
            dh = (hy[:, i, e_reg[2]] - hy[:, i.start - 1:i.stop - 1, e_reg[2]]) * inv_dx
            ez[e_reg] += cb_slab * (ra1 * dh + rb * phi_e)
        else:
            j = e_reg[2]
            dh = (hx[:, e_reg[1], j] - hx[:, e_reg[1], j.start - 1:j.stop - 1]) * inv_dy
            ez[e_reg] -= cb_slab * (ra1 * dh + rb * phi_e)
        phi_e.mul_(re).sub_(rf * dh)
