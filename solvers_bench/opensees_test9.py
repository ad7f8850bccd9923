"""OpenSeesPy model of the Augusta test-9 free vibration, for the solver benchmark.

The same four-degree-of-freedom model as the hbis engine (thesis Sec 4.7, Table 4.3,
Eqs 4.38 and 4.40), built from ``../shared/data/augusta-twin/truth.json`` (test
``"09"``: ``declared_model`` and ``model_lumped``) and run in OpenSeesPy:

* a 1-D chain of nodes (``ndm=1, ndf=1``): ground (fixed), base, floor 1, floor 2, roof,
  with the lumped masses (t) on the four free nodes;
* superstructure: the global stiffness and damping of the superstructure (Eq 4.40 without
  the isolation) have zero row sums, so they are exactly a network of springs and
  dashpots between every pair of nodes, ``k_ij = -K_ij`` and ``c_ij = -C_ij``; each pair
  is one ``zeroLength`` element with an ``Elastic`` material ``(E=-K_ij, eta=-C_ij)``
  (6 elements; some springs are negative, the assembled matrices are exactly K and C);
* rubber: ``Steel01(F_y, E0=k0, b=k1/k0)``, the bilinear kinematic-hardening law of the
  lumped 16 HDRB (exact, no isotropic hardening);
* friction: ``ElasticPP(k_f, F_f0/k_f)`` between ground and base, an elastic-perfectly
  plastic analogue of Coulomb friction whose stick phase is a stiff spring ``k_f``;
* initial state: a static displacement-controlled push of the base to ``u0`` (rubber on
  its monotonic loading branch, friction at ``+mu N``, superstructure undeformed), the
  push load ``P0`` held constant, then released linearly to zero over the ramp of the
  test (0.02 s) in a transient analysis (Newmark average acceleration by default).

The module imports OpenSeesPy only inside :func:`run_opensees_test9`, so that a caller
can report a missing optional dependency (``pip install hbis[bench]``) by catching
:class:`ImportError`.
"""

from __future__ import annotations

import argparse
import ctypes
import importlib.util
import json
import os
import statistics
import sys
import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from hbis.errors import ConfigError, SolverError

ROOT = Path(__file__).resolve().parents[1]
#: The shared datasets sit beside the checkout (``../shared/data``).
SHARED = ROOT.parent / "shared" / "data"
TRUTH_PATH = SHARED / "augusta-twin" / "truth.json"
REFERENCE_PATH = SHARED / "reference" / "test09_free.npz"
TEST_ID = "09"
DOF_NAMES = ("base", "floor1", "floor2", "roof")

#: Stick stiffness of the elastic-perfectly-plastic friction analogue (kN/m). The stick
#: phase of a spring this stiff lasts its own period 2 pi sqrt(m_b / k_f) = 1.8 ms before
#: the force follows the load; softer springs lag the release (k_f = 1e8 kN/m gives
#: 0.1 mm, 1e9 gives 0.017 mm at h = 1 ms); stiffer ones (>= 5e10) make Newton cycle
#: between stick and slip at h = 1 ms. See solvers_bench/README.md.
K_FRICTION = 1.0e10
#: HHT parameter when ``scheme="hht"`` (OpenSees convention: 1 is Newmark, 2/3 the most damped).
HHT_ALPHA = 0.9
#: Convergence test of every Newton iteration: displacement increment norm (m), iterations.
DISP_TOL_M = 1.0e-12
MAX_ITER = 50
#: Static push increments from 0 to u0 (displacement control on the base).
N_PUSH = 100
#: Fallback ladder when a transient step fails: other Newton variants, then sub-steps.
FALLBACK_ALGORITHMS = (("NewtonLineSearch",), ("Newton",))
SUBSTEPS = (4, 16)
SCHEMES = ("newmark", "hht")


@dataclass(frozen=True)
class Test9Model:
    """Declared test-9 model, as read from truth.json.

    Attributes
    ----------
    masses_t : ndarray, shape (4,)
        Lumped masses of base, floor 1, floor 2, roof (t).
    frequencies_hz, damping_ratios : ndarray, shape (3,)
        Fixed-base modal frequencies (Hz) and damping ratios (-) of the superstructure.
    modes : ndarray, shape (3, 3)
        Mode shapes as columns, rows = floor 1, floor 2, roof.
    k0_kn_m, k1_kn_m, f_y_kn : float
        Lumped rubber: initial and post-yield stiffness (kN/m), yield force (kN).
    f_f0_kn : float
        Lumped Coulomb friction force mu N (kN).
    u0_m, ramp_s : float
        Initial displacement of every DOF (m) and duration of the push-load release (s).
    """

    masses_t: np.ndarray
    frequencies_hz: np.ndarray
    damping_ratios: np.ndarray
    modes: np.ndarray
    k0_kn_m: float
    k1_kn_m: float
    f_y_kn: float
    f_f0_kn: float
    u0_m: float
    ramp_s: float


def load_test9_model(path: Path = TRUTH_PATH) -> Test9Model:
    """Read the declared test-9 model from a truth.json file.

    Parameters
    ----------
    path : Path
        The augusta-twin ``truth.json``.

    Returns
    -------
    Test9Model

    Raises
    ------
    ConfigError
        If the file lacks a field of the test-9 model.
    """
    try:
        truth = json.loads(Path(path).read_text())
        superstructure = truth["declared_model"]["superstructure"]
        test = truth["tests"][TEST_ID]
        lumped = test["model_lumped"]
        rubber = lumped["rubber_lumped"]
        return Test9Model(
            masses_t=np.asarray(lumped["masses_t"], dtype=float),
            frequencies_hz=np.asarray(superstructure["fixed_base_freq_hz"], dtype=float),
            damping_ratios=np.asarray(superstructure["damping_ratio"], dtype=float),
            modes=np.asarray(superstructure["mode_shapes_columns"], dtype=float),
            k0_kn_m=float(rubber["k0"]),
            k1_kn_m=float(rubber["k1"]),
            f_y_kn=float(rubber["F_y"]),
            f_f0_kn=float(lumped["friction_lumped"]["F_f0"]),
            u0_m=float(test["params"]["u0"]),
            ramp_s=float(test["scenario"]["release_ramp_s"]),
        )
    except KeyError as missing:
        raise ConfigError(f"{path}: test {TEST_ID!r} lacks field {missing}") from None


def superstructure_matrices(model: Test9Model) -> tuple[np.ndarray, np.ndarray]:
    """Global 4x4 stiffness and damping of the superstructure (Eqs 4.38, 4.40).

    ``K_ss = M_ss (sum_n w_n^2 phi_n phi_n^T / M_n) M_ss`` and ``C_ss`` likewise with
    ``2 zeta_n w_n``, ``M_n = phi_n^T M_ss phi_n``, mapped to the absolute-relative-to-
    ground DOFs by ``T = [-1 | I]`` (floor drifts relative to the base): ``K = T^T K_ss T``.
    ``M_ss`` is taken from the lumped masses of the test (already scaled by
    ``m_total/2400``); the construction is linear in ``M_ss``, so K and C carry the same
    scale, as truth.json's construction says.

    Returns
    -------
    K : ndarray, shape (4, 4)
        Superstructure stiffness (kN/m), rows and columns base, floor 1, floor 2, roof.
    C : ndarray, shape (4, 4)
        Superstructure damping (kN s/m).
    """
    m_ss = np.diag(model.masses_t[1:])
    omega = 2.0 * np.pi * model.frequencies_hz
    phi = model.modes
    modal_mass = np.einsum("in,ij,jn->n", phi, m_ss, phi)
    k_ss = m_ss @ (phi * (omega**2 / modal_mass)) @ phi.T @ m_ss
    c_ss = m_ss @ (phi * (2.0 * model.damping_ratios * omega / modal_mass)) @ phi.T @ m_ss
    drift = np.hstack([-np.ones((3, 1)), np.eye(3)])
    return drift.T @ k_ss @ drift, drift.T @ c_ss @ drift


def import_opensees():
    """Import ``openseespy.opensees``.

    The Linux wheel (openseespylinux 3.7) ships ``libblas.so.3`` in its ``lib/`` folder,
    but the bundled ``liblapack.so.3`` does not find it there when the system has no
    BLAS; preloading the bundled copy resolves it.

    Raises
    ------
    ImportError
        If OpenSeesPy is not installed or cannot be loaded.
    """
    try:
        import openseespy.opensees as ops
    except ModuleNotFoundError as error:
        raise ImportError(
            "OpenSeesPy not installed; install the optional extra: pip install hbis[bench]"
        ) from error
    except (ImportError, RuntimeError) as error:
        spec = importlib.util.find_spec("openseespylinux")
        blas = None if spec is None else Path(spec.origin).parent / "lib" / "libblas.so.3"
        if blas is None or not blas.exists():
            raise ImportError(f"OpenSeesPy cannot be loaded: {error}") from error
        ctypes.CDLL(str(blas), mode=ctypes.RTLD_GLOBAL)
        try:
            import openseespy.opensees as ops
        except (ImportError, RuntimeError) as retry:
            raise ImportError(f"OpenSeesPy cannot be loaded: {retry}") from retry
    return ops


def _analysis_options(ops, algorithm: tuple) -> None:
    ops.constraints("Plain")
    ops.numberer("Plain")
    ops.system("FullGeneral")
    ops.test("NormDispIncr", DISP_TOL_M, MAX_ITER)
    ops.algorithm(*algorithm)


def _build(ops, model: Test9Model, k_friction: float) -> None:
    """Nodes 0 (ground) to 4 (roof), superstructure, rubber and friction elements."""
    stiffness, damping = superstructure_matrices(model)
    ops.wipe()
    ops.model("basic", "-ndm", 1, "-ndf", 1)
    ops.node(0, 0.0)
    ops.fix(0, 1)
    for dof, mass in enumerate(model.masses_t):
        ops.node(dof + 1, 0.0, "-mass", float(mass))
    tag = 0
    for i in range(4):
        for j in range(i + 1, 4):
            tag += 1
            ops.uniaxialMaterial("Elastic", tag, -stiffness[i, j], -damping[i, j])
            ops.element("zeroLength", tag, i + 1, j + 1, "-mat", tag, "-dir", 1)
    b = model.k1_kn_m / model.k0_kn_m
    ops.uniaxialMaterial("Steel01", 101, model.f_y_kn, model.k0_kn_m, b)
    ops.element("zeroLength", 101, 0, 1, "-mat", 101, "-dir", 1)
    ops.uniaxialMaterial("ElasticPP", 201, k_friction, model.f_f0_kn / k_friction)
    ops.element("zeroLength", 201, 0, 1, "-mat", 201, "-dir", 1)


def _push(ops, model: Test9Model) -> float:
    """Static push of the base to u0; returns the push load P0 (kN), held constant."""
    ops.timeSeries("Linear", 1)
    ops.pattern("Plain", 1, 1)
    ops.load(1, 1.0)
    _analysis_options(ops, ("Newton",))
    ops.integrator("DisplacementControl", 1, 1, model.u0_m / N_PUSH)
    ops.analysis("Static")
    if ops.analyze(N_PUSH) != 0:
        raise SolverError(f"OpenSees static push to u0 = {model.u0_m} m did not converge")
    p0 = ops.getLoadFactor(1)
    ops.loadConst("-time", 0.0)
    return p0


def _release(ops, model: Test9Model, p0: float, scheme: str) -> None:
    """Add the release load -P0 * min(t/ramp, 1) and set up the transient analysis."""
    ops.timeSeries("Path", 2, "-time", 0.0, model.ramp_s, 1.0e6, "-values", 0.0, 1.0, 1.0)
    ops.pattern("Plain", 2, 2)
    ops.load(1, -p0)
    ops.wipeAnalysis()
    _analysis_options(ops, ("KrylovNewton",))
    if scheme == "newmark":
        ops.integrator("Newmark", 0.5, 0.25)
    else:
        ops.integrator("HHT", HHT_ALPHA)
    ops.analysis("Transient")


def _step(ops, dt: float, step: int) -> int:
    """Advance one step of dt; returns how many fallbacks it needed (0 normally)."""
    if ops.analyze(1, dt) == 0:
        return 0
    fallbacks = 0
    for algorithm in FALLBACK_ALGORITHMS:
        fallbacks += 1
        ops.algorithm(*algorithm)
        ok = ops.analyze(1, dt) == 0
        ops.algorithm("KrylovNewton")
        if ok:
            return fallbacks
    for n_sub in SUBSTEPS:
        fallbacks += 1
        if ops.analyze(n_sub, dt / n_sub) == 0:
            return fallbacks
    raise SolverError(
        f"OpenSees transient step {step} (t = {(step + 1) * dt:.6g} s, dt = {dt} s) "
        f"did not converge with KrylovNewton, {FALLBACK_ALGORITHMS} or sub-steps {SUBSTEPS}"
    )


def run_opensees_test9(
    dt: float = 0.001,
    t_end: float = 6.0,
    *,
    k_friction: float = K_FRICTION,
    scheme: str = "newmark",
    truth_path: Path = TRUTH_PATH,
) -> dict:
    """Simulate the test-9 free vibration in OpenSeesPy.

    Parameters
    ----------
    dt : float
        Time step (s).
    t_end : float
        Duration after the start of the release (s); a whole number of steps.
    k_friction : float
        Stick stiffness of the elastic-perfectly-plastic friction analogue (kN/m).
    scheme : {"newmark", "hht"}
        Newmark average acceleration, or HHT with ``alpha = HHT_ALPHA``.
    truth_path : Path
        The augusta-twin truth.json holding the test-9 model.

    Returns
    -------
    dict
        ``time`` (n,) s from the start of the release; ``u`` (n, 4) m relative to the
        ground, columns base, floor 1, floor 2, roof; ``wall_s`` the wall time (s) of the
        model build, static push and transient analysis; ``notes`` the modelling choices.

    Raises
    ------
    ImportError
        If OpenSeesPy is not installed or cannot be loaded.
    ConfigError
        If dt, t_end, k_friction or scheme is invalid.
    SolverError
        If OpenSees fails to converge.
    """
    if not (np.isfinite(dt) and dt > 0.0):
        raise ConfigError(f"dt must be a positive number of seconds, got {dt!r}")
    n_steps = int(round(t_end / dt)) if np.isfinite(t_end) and t_end > 0.0 else 0
    if n_steps < 1 or abs(n_steps * dt - t_end) > 1e-9 * t_end:
        raise ConfigError(f"t_end must be a positive multiple of dt = {dt} s, got {t_end!r}")
    if not (np.isfinite(k_friction) and k_friction > 0.0):
        raise ConfigError(f"k_friction must be a positive stiffness in kN/m, got {k_friction!r}")
    if scheme not in SCHEMES:
        raise ConfigError(f"scheme must be one of {SCHEMES}, got {scheme!r}")
    ops = import_opensees()
    model = load_test9_model(truth_path)
    ops.logFile(os.devnull, "-noEcho")

    start = time.perf_counter()
    _build(ops, model, k_friction)
    p0 = _push(ops, model)
    _release(ops, model, p0, scheme)
    u = np.empty((n_steps + 1, 4))
    u[0] = [ops.nodeDisp(node, 1) for node in range(1, 5)]
    fallbacks = 0
    for step in range(n_steps):
        fallbacks += _step(ops, dt, step)
        u[step + 1] = [ops.nodeDisp(node, 1) for node in range(1, 5)]
    wall_s = time.perf_counter() - start
    ops.wipe()

    integrator = "Newmark(1/2, 1/4)" if scheme == "newmark" else f"HHT(alpha={HHT_ALPHA})"
    notes = (
        f"OpenSeesPy {ops.version()}; 1-D chain ground-base-floor1-floor2-roof; "
        "superstructure = 6 zeroLength Elastic(E=-K_ij, eta=-C_ij) between every node pair "
        f"(exact K, C); rubber Steel01(Fy={model.f_y_kn:.2f} kN, E0={model.k0_kn_m:g} kN/m, "
        f"b={model.k1_kn_m / model.k0_kn_m:.4f}); friction ElasticPP(k={k_friction:.3g} kN/m, "
        f"Fy={model.f_f0_kn:g} kN); static push to u0={model.u0_m} m, P0={p0:.2f} kN, "
        f"release over {model.ramp_s} s; {integrator}, KrylovNewton, NormDispIncr "
        f"{DISP_TOL_M:g} m; steps needing a fallback: {fallbacks}"
    )
    return {"time": np.arange(n_steps + 1) * dt, "u": u, "wall_s": wall_s, "notes": notes}


def _on_reference_grid(time_s, u, ref_time, ref_u):
    """Samples of both histories at the times they share (the coarser grid)."""
    ref_dt = ref_time[1] - ref_time[0]
    k = np.rint(time_s / ref_dt)
    shared = (np.abs(time_s / ref_dt - k) < 1e-6) & (k < len(ref_time))
    return u[shared], ref_u[k[shared].astype(int)]


def main(argv: list[str] | None = None) -> int:
    """Print wall time and deviations from the reference for the OpenSeesPy model."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--dt", type=float, default=0.001, help="time step (s)")
    parser.add_argument("--runs", type=int, default=5, help="runs for the median wall time")
    parser.add_argument("--k-friction", type=float, default=K_FRICTION, help="kN/m")
    parser.add_argument("--scheme", choices=SCHEMES, default="newmark")
    args = parser.parse_args(argv)
    try:
        results = [
            run_opensees_test9(args.dt, k_friction=args.k_friction, scheme=args.scheme)
            for _ in range(max(args.runs, 1))
        ]
    except ImportError as error:
        print(error, file=sys.stderr)
        return 2
    walls = [r["wall_s"] for r in results]
    result = results[-1]
    reference = np.load(REFERENCE_PATH)
    ours, ref = _on_reference_grid(result["time"], result["u"], reference["time"], reference["u"])
    print(result["notes"])
    print(
        f"h = {args.dt * 1e3:g} ms, {len(result['time']) - 1} steps: wall time median "
        f"{statistics.median(walls):.3f} s (min {min(walls):.3f}, max {max(walls):.3f}, "
        f"{len(walls)} runs)"
    )
    print(f"{'DOF':8s} {'max|u-u_ref| mm':>16s} {'u(6 s) mm':>11s} {'u_ref(6 s) mm':>14s} {'diff mm':>9s}")
    for dof, name in enumerate(DOF_NAMES):
        error_mm = 1e3 * np.abs(ours[:, dof] - ref[:, dof]).max()
        end, end_ref = 1e3 * ours[-1, dof], 1e3 * ref[-1, dof]
        print(f"{name:8s} {error_mm:16.5f} {end:11.5f} {end_ref:14.5f} {end - end_ref:9.5f}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
