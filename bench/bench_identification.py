"""Identification speed, memory and the large real-data benchmarks.

- N4SID (MOESP, order 6, automatic horizons) on 2x2, n = 6 data at N = 2k, 20k, 200k, as a
  multiple of one LAPACK QR (``dgeqrf``: the faster of ``scipy.linalg.qr(mode='r')`` and
  ``numpy.linalg.qr(mode='r')``) of the block-Hankel data matrix of the same window, prebuilt in
  Fortran order, timed in rounds alternating with n4sid's (the ratio is the median of the rounds'
  ratios: bench.run.paired_times). Goals (issue 4): <= 2x at 2k, <= 1.0x at 200k.
- Peak traced memory of that N4SID at N = 200k against the size of the Hankel matrix.
- ARX (2x2, na = nb = 2, nk = 1) at N = 1e6, against ``numpy.linalg.lstsq`` on the prebuilt
  regressor. Goal: <= 1.5x. The ARX call includes what it returns: operating point, covariance,
  the state-space form, its initial state and estimation fit.
- The same problems with nfoursid (PO-MOESP; its full SVD needs N^2 memory, so only N = 2k) and
  sysidentpy (FROLS, one MISO model per output with its own output lags), from the bench extra.
- The rig plants' recipes (:mod:`sysid.recipes`): ARX, N4SID and PEM on each plant's standard
  PRBS record, as the workbench run does, against simulating the plant's three standard records
  in the same run; the note gives the worst validation fit of the N4SID model.
- Silverbox and Wiener-Hammerstein (65k and 100k training samples): n4sid, PEM and ARX with the
  protocol of tests/identification/test_identification_real.py, simulation RMSE and fit on the
  official test splits (the n4sid and ARX figures are also asserted there; PEM, tens of seconds
  on Silverbox, only here).

Run: ``python -m bench --only identification`` (``--quick``: smaller sizes, no real data).
"""

from __future__ import annotations

import time
import warnings
from pathlib import Path

import numpy as np
import scipy.linalg

from bench.run import Row, best_time, paired_times, peak_memory
from sysid import arx, metrics, pem, subspace
from sysid.data import Experiment, split

AREA = "identification"
ROOT = Path(__file__).resolve().parents[1]


def _system(seed: int = 0):
    """A fixed stable 2x2 system of order 6 (poles 0.5-0.95, real and complex)."""
    rng = np.random.default_rng(seed)
    A = np.zeros((6, 6))
    for k, (r, th) in enumerate([(0.95, 0.3), (0.8, 1.2), (0.6, 2.0)]):
        A[2 * k : 2 * k + 2, 2 * k : 2 * k + 2] = r * np.array([[np.cos(th), -np.sin(th)], [np.sin(th), np.cos(th)]])
    T = rng.standard_normal((6, 6)) + 3 * np.eye(6)
    A = T @ A @ np.linalg.inv(T)
    return A, rng.standard_normal((6, 2)), rng.standard_normal((2, 6))


def _data(N: int, seed: int = 1) -> Experiment:
    from sysid import _lti

    A, B, C = _system()
    rng = np.random.default_rng(seed)
    u = rng.standard_normal((N, 2))
    y = _lti.simulate(A, B, C, np.zeros((2, 2)), u)[0]
    y += 0.1 * y.std(axis=0) * rng.standard_normal((N, 2))  # 20 dB
    return Experiment(u=u, y=y, dt=1.0)


def _hankel(exp: Experiment, s: int) -> np.ndarray:
    """The block-Hankel data matrix n4sid factors (rows t: u(t..t+s-1), y(t..t+s-1)), Fortran order."""
    J = exp.N - s + 1
    H = np.empty((J, s * (exp.nu + exp.ny)), order="F")
    for j in range(s):
        H[:, j * exp.nu : (j + 1) * exp.nu] = exp.u[j : j + J]
        H[:, s * exp.nu + j * exp.ny : s * exp.nu + (j + 1) * exp.ny] = exp.y[j : j + J]
    return H


def bench_n4sid(quick: bool) -> list[Row]:
    rows = []
    sizes = [2000, 20000] if quick else [2000, 20000, 200000]
    goals = {2000: 2.0, 200000: 1.0}
    for N in sizes:
        exp = _data(N)
        m = subspace.n4sid(exp, 6)
        s = m.provenance["subspace"]["window"]
        H = _hankel(exp, s)
        t_sp = best_time(lambda H=H: scipy.linalg.qr(H, mode="r", check_finite=False), repeat=3)
        t_np = best_time(lambda H=H: np.linalg.qr(H, mode="r"), repeat=3)
        # the faster of the two QRs, timed again in rounds alternating with n4sid's
        qr = (lambda H=H: np.linalg.qr(H, mode="r")) if t_np <= t_sp else (
            lambda H=H: scipy.linalg.qr(H, mode="r", check_finite=False)
        )
        t_ours, base, ratio = paired_times(
            lambda exp=exp: subspace.n4sid(exp, 6), qr, rounds=9 if N < 200000 else 3, min_time=0.1
        )
        goal = goals.get(N)
        rows.append(
            Row(
                AREA,
                f"n4sid 2x2 n=6 N={N}",
                t_ours,
                "s",
                baseline=f"dgeqrf of the {H.shape[0]}x{H.shape[1]} Hankel matrix: {base * 1e3:.3g} ms "
                f"(scipy {t_sp * 1e3:.3g}, numpy {t_np * 1e3:.3g}); ratio: median of alternating rounds",
                ratio=ratio,
                goal=f"<= {goal:g}x" if goal else "",
                met=None if goal is None else bool(ratio <= goal),
                note=f"horizons {tuple(m.provenance['subspace']['horizon'])}; val fit vs ceiling in tests",
            )
        )
        if N == 20000:
            t_auto = best_time(lambda exp=exp: subspace.n4sid(exp, "auto"), repeat=3)
            rows.append(
                Row(
                    AREA,
                    f"n4sid 2x2 order='auto' (1..10) N={N}",
                    t_auto,
                    "s",
                    baseline=f"the same Hankel QR: {base * 1e3:.3g} ms",
                    ratio=t_auto / base,
                    note="ten candidate models scored by one-step prediction errors",
                )
            )
        if N == 200000:
            peak = peak_memory(lambda exp=exp: subspace.n4sid(exp, 6))
            hmib = H.nbytes / 2**20
            dmib = (exp.u.nbytes + exp.y.nbytes) / 2**20
            rows.append(
                Row(
                    AREA,
                    f"n4sid peak memory N={N}",
                    peak,
                    "MiB",
                    baseline=f"the Hankel matrix: {hmib:.4g} MiB (the data: {dmib:.3g} MiB)",
                    ratio=peak / hmib,
                    goal="O(horizon^2) work space, not O(N horizon)",
                    met=bool(peak < hmib),
                )
            )
        del H
    return rows


def _arx_data(N: int) -> tuple[Experiment, np.ndarray, np.ndarray]:
    rng = np.random.default_rng(2)
    u = rng.standard_normal((N, 2))
    e = 0.1 * rng.standard_normal((N, 2))
    A1 = np.array([[-0.5, 0.1], [0.2, -0.3]])
    A2 = np.array([[0.1, 0.0], [0.05, 0.2]])
    B1 = np.array([[1.0, 0.5], [0.0, 1.0]])
    B2 = np.array([[0.3, 0.0], [0.2, -0.4]])
    # y(t) = -A1 y(t-1) - A2 y(t-2) + B1 u(t-1) + B2 u(t-2) + e(t), through its state-space form
    F, G, C, D, K = arx.arx_statespace(np.stack([np.eye(2), A1, A2]), np.stack([np.zeros((2, 2)), B1, B2]))
    from sysid import _lti

    y = _lti.simulate(F, np.hstack([G, K]), C, np.hstack([D, np.eye(2)]), np.hstack([u, e]))[0]
    exp = Experiment(u=u, y=y, dt=1.0)
    Phi = np.hstack([-y[1:-1], -y[:-2], u[1:-1], u[:-2]])
    return exp, Phi, y[2:]


def bench_arx(quick: bool) -> list[Row]:
    N = 100000 if quick else 1000000
    exp, Phi, Y = _arx_data(N)
    t_ours = best_time(lambda: arx.arx(exp, 2, 2, 1), repeat=3)
    t_ls = best_time(lambda: np.linalg.lstsq(Phi, Y, rcond=None), repeat=3)
    rows = [
        Row(
            AREA,
            f"arx 2x2 na=nb=2 N={N}",
            t_ours,
            "s",
            baseline=f"numpy lstsq on the prebuilt {Phi.shape[0]}x{Phi.shape[1]} regressor: {t_ls * 1e3:.4g} ms",
            ratio=t_ours / t_ls,
            goal="<= 1.5x",
            met=bool(t_ours / t_ls <= 1.5),
            note="includes operating point, covariance, state-space form, x0 and estimation fit",
        )
    ]
    try:
        from sysidentpy.basis_function import Polynomial
        from sysidentpy.model_structure_selection import FROLS
        from sysidentpy.parameter_estimation import LeastSquares
    except ImportError:
        rows.append(Row(AREA, f"sysidentpy arx N={N}", float("nan"), "s", note="sysidentpy not installed"))
    else:

        def sip():
            with warnings.catch_warnings():
                warnings.simplefilter("ignore")
                for i in range(2):
                    m = FROLS(
                        order_selection=False,
                        n_terms=6,
                        ylag=2,
                        xlag=[[1, 2], [1, 2]],
                        basis_function=Polynomial(degree=1),
                        estimator=LeastSquares(),
                    )
                    m.fit(X=exp.u, y=exp.y[:, i : i + 1])

        t0 = time.perf_counter()
        sip()
        t_sip = time.perf_counter() - t0
        rows.append(
            Row(
                AREA,
                f"sysidentpy FROLS arx N={N}",
                t_sip,
                "s",
                baseline=f"sysid arx: {t_ours:.3g} s",
                ratio=t_sip / t_ours,
                note="two MISO models (sysidentpy has no MIMO ARX; own-output lags only)",
            )
        )
    return rows


def bench_nfoursid(quick: bool) -> list[Row]:
    try:
        import pandas as pd
        from nfoursid.nfoursid import NFourSID
    except ImportError:
        return [Row(AREA, "nfoursid", float("nan"), "s", note="nfoursid not installed")]
    rows = []
    N = 2000
    exp = _data(N)
    df = pd.DataFrame(np.hstack([exp.u, exp.y]), columns=["u1", "u2", "y1", "y2"])
    m = subspace.n4sid(exp, 6)
    p = m.provenance["subspace"]["horizon"][0]

    def nfs():
        n = NFourSID(df, output_columns=["y1", "y2"], input_columns=["u1", "u2"], num_block_rows=p)
        n.subspace_identification()
        return n.system_identification(rank=6)

    t_nfs = best_time(nfs, repeat=3)
    t_ours = best_time(lambda: subspace.n4sid(exp, 6), repeat=3)
    rows.append(
        Row(
            AREA,
            f"nfoursid 2x2 n=6 N={N}",
            t_nfs,
            "s",
            baseline=f"sysid n4sid: {t_ours * 1e3:.3g} ms",
            ratio=t_nfs / t_ours,
            note="not run at 20k/200k: its full SVD of the projection needs N^2 doubles (3.2 GB at 20k)",
        )
    )
    return rows


def _real_rows() -> list[Row]:
    import scipy.io

    real = next(
        (p for p in (ROOT / "datasets" / "real", ROOT.parent / "shared" / "datasets" / "real") if p.is_dir()), None
    )
    if real is None:
        return [Row(AREA, "real data", float("nan"), "", note="datasets/real not found")]
    sets = []
    d = scipy.io.loadmat(real / "silverbox" / "SNLS80mV.mat")
    u, y = d["V1"].ravel()[40650:127400], d["V2"].ravel()[40650:127400]
    k = int(0.75 * u.size)
    dt = 2**14 / 1e7
    sets.append(("silverbox", Experiment(u=u[:k], y=y[:k], dt=dt), Experiment(u=u[k:], y=y[k:], dt=dt), 50))
    d = scipy.io.loadmat(real / "wiener_hammerstein" / "WienerHammerBenchMark.mat")
    u, y = d["uBenchMark"].ravel()[5200:184000], d["yBenchMark"].ravel()[5200:184000]
    dt = 1 / 51200
    sets.append(
        (
            "wiener-hammerstein",
            Experiment(u=u[:100000], y=y[:100000], dt=dt),
            Experiment(u=u[100000:], y=y[100000:], dt=dt),
            50,
        )
    )
    rows = []
    for name, train, test, skip in sets:
        est, val = split(train, 2 / 3)
        t0 = time.perf_counter()
        n = subspace.select_order(est, val=val, criterion="val").chosen
        ss = subspace.n4sid(train, n)
        t_ss = time.perf_counter() - t0
        c = metrics.compare(ss, test, skip=skip)
        rows.append(
            Row(
                AREA,
                f"{name} n4sid (n={n}) test RMSE",
                float(c.rmse[0, 0]),
                "V",
                note=f"fit {c.fit[0, 0]:.2f} %; order by validation in the train split; {t_ss:.1f} s",
            )
        )
        t0 = time.perf_counter()
        p = pem.pem(train, ss)
        t_pem = time.perf_counter() - t0
        c = metrics.compare(p, test, skip=skip)
        rows.append(
            Row(
                AREA,
                f"{name} pem (n={n}) test RMSE",
                float(c.rmse[0, 0]),
                "V",
                note=f"fit {c.fit[0, 0]:.2f} %; output-error refinement of the n4sid model; {t_pem:.1f} s, "
                f"{p.provenance['pem']['nfev']} evaluations",
            )
        )
        t0 = time.perf_counter()
        nk = arx.delayest(train)
        table = arx.arxstruc(est, val, na=range(1, 11), nb=range(1, 11), nk=nk)
        na, nb, _ = arx.selstruc(table, "val")
        r = arx.arx(train, na, nb, nk)
        t_arx = time.perf_counter() - t0
        c = metrics.compare(r.model, test, skip=skip)
        rows.append(
            Row(
                AREA,
                f"{name} arx ({na},{nb},{int(nk[0, 0])}) test RMSE",
                float(c.rmse[0, 0]),
                "V",
                note=f"fit {c.fit[0, 0]:.2f} %; structure by arxstruc/selstruc on validation; {t_arx:.1f} s",
            )
        )
    return rows


def bench_plants(quick: bool) -> list[Row]:
    from plants import get_plant
    from plants.rig import excited_inputs
    from plants.standard import standard_experiment
    from sysid import recipes
    from sysid.data import select
    from sysid.pipeline.identify import VALIDATION

    rows = []
    for name in recipes.RECIPES:
        plant = get_plant(name)
        ins = excited_inputs(plant, plant.rig_defaults.amplitude)
        t0 = time.perf_counter()
        recs = {r: standard_experiment(plant, r, quick=quick) for r in ("prbs", *VALIDATION)}
        t_gen = time.perf_counter() - t0
        est = select(recs["prbs"], inputs=ins, states=[])
        val = [select(recs[r], inputs=ins, states=[]) for r in VALIDATION]
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            t0 = time.perf_counter()
            res = recipes.identify(est, recipes.recipe_for(name), val=val, quick=quick)
            t_id = time.perf_counter() - t0
        worst = min(float(np.min(metrics.compare(res.n4sid, v).fit)) for v in val)
        rows.append(
            Row(
                AREA,
                f"recipe {name} (N={est.N})",
                t_id,
                "s",
                baseline=f"simulating its 3 standard records: {t_gen:.3g} s",
                ratio=t_id / t_gen,
                note=f"n4sid nx={res.n4sid.nx}, worst validation fit {worst:.1f} %; ARX {res.arx_orders}",
            )
        )
    return rows


def bench_real(quick: bool) -> list[Row]:
    if quick:
        return []
    return _real_rows()


BENCHMARKS = [bench_n4sid, bench_arx, bench_nfoursid, bench_plants, bench_real]
