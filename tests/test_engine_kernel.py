"""The kernel's step matrices, filled in place without LAPACK, against the formulas of
docs/engine.md evaluated with numpy."""

from __future__ import annotations

import numpy as np
import pytest
from engine_cases import augusta_config

from hbis.engine import kernel
from hbis.engine.timeloop import step_data


def _numpy_step(asm, h):
    """S⁻¹ and its products, and D in normalised unknowns, by numpy (np.linalg.inv)."""
    rb, fr = asm.rubber, asm.friction
    k1 = rb.k_e * rb.k_h / (rb.k_e + rb.k_h)
    Kr = (rb.B * k1) @ rb.B.T
    S = asm.M / h + 0.5 * asm.C + 0.25 * h * (asm.K + Kr)
    Sinv = np.linalg.inv(S)
    alpha = rb.k_e / (rb.k_e + rb.k_h)
    G = np.hstack([rb.B * (0.5 * alpha), fr.B])
    D = G.T @ Sinv @ G + np.diag(np.concatenate([1.0 / (h * (rb.k_e + rb.k_h)), np.zeros(fr.F_f0.size)]))
    U = np.concatenate([rb.F_y, fr.F_f0])
    scale = np.where(U > 0, U, 1.0)
    return {"Sinv": Sinv, "SAv": Sinv @ (asm.M / h - 0.5 * asm.C - 0.25 * h * (asm.K + Kr)),
            "SAu": -Sinv @ (asm.K + 0.5 * Kr), "SBr": Sinv @ rb.B, "SG": Sinv @ G,
            "Dn": scale[:, None] * D * scale[None, :]}


@pytest.mark.parametrize("h", [0.001, 0.00037])
def test_step_matrices_match_numpy(h):
    asm = augusta_config().building.assemble()
    ref = _numpy_step(asm, h)
    sd = step_data(asm, 0.001)
    if h != 0.001:  # an event sub-step: the same arrays refilled for another h
        sd = kernel.fill_step(kernel.substep_buffers(sd, asm.n_dof)[0], h)
    assert sd.h == h
    for name, want in ref.items():
        got = getattr(sd, name)
        assert np.abs(got - want).max() <= 1e-12 * np.abs(want).max(), name


def test_free_set_inverses_invert_every_principal_block():
    sd = step_data(augusta_config().building.assemble(), 0.001)
    m = sd.Dn.shape[0]
    for mask in range(1, 2**m):
        idx = [k for k in range(m) if mask >> k & 1]
        want = np.zeros((m, m))
        block = sd.Dn[np.ix_(idx, idx)]
        want[np.ix_(idx, idx)] = np.linalg.inv(block)
        # both inverses carry round-off of order cond · eps
        assert np.abs(sd.Dinv[mask] - want).max() <= 1e-14 * np.linalg.cond(block) * np.abs(want).max()
