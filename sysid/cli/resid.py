"""``sysid resid MODEL DATA``: residual whiteness and input independence tests (MATLAB's resid)."""

from __future__ import annotations

import argparse

from sysid.cli._common import Formatter, add_data_args, emit_json, load_data

EXAMPLE = """examples:
  sysid resid servo.json datasets/servo_cylinder_multisine
  sysid resid dryer.json datasets/real/daisy/dryer.dat --inputs 0 --outputs 1 --dt 0.08 --json

Residuals are one-step prediction errors (simulation errors for an output-error model). Bounds
are 99 %: 2.58/sqrt(N) for the autocorrelation, and for the input cross-correlation the bound
that accounts for a coloured input; chi-square p-values below 0.01 fail the test.
"""


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser(
        "resid",
        help="residual analysis: whiteness and independence from the inputs",
        description="Residual autocorrelation and input cross-correlation with 99 % bounds and chi-square tests.",
        epilog=EXAMPLE,
        formatter_class=Formatter,
    )
    p.add_argument("model", metavar="MODEL", help="model file (JSON)")
    add_data_args(p)
    p.add_argument("--max-lag", type=int, default=25, help="largest lag M (default 25)")
    p.add_argument("--json", action="store_true", help="print the correlations and tests as JSON on stdout")
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    from sysid import metrics
    from sysid.models import load_model

    model = load_model(args.model)
    exp = load_data(args)
    res = metrics.resid(model, exp, max_lag=args.max_lag)
    if args.json:
        d = res.to_dict()
        d.update(model=str(args.model), data=str(args.data))
        emit_json(d)
        return 0
    d = res.to_dict()
    print(f"{args.model} on {args.data}: N={res.N}, lags -{res.max_lag}..{res.max_lag}, 99 % bounds")
    print(f"{'residual':<16} {'outside':>8} {'chi2':>10} {'dof':>4} {'p':>8}  verdict")
    for name, a in d["autocorrelation"].items():
        verdict = "white" if a["white"] else "NOT white"
        print(f"{name:<16} {a['outside']:>8} {a['chi2']:>10.2f} {a['dof']:>4} {a['p']:>8.3g}  {verdict}")
    print(f"{'residual~input':<16} {'outside':>8} {'chi2':>10} {'dof':>4} {'p':>8}  verdict")
    for name, c in d["cross_correlation"].items():
        verdict = "independent" if c["independent"] else "NOT independent"
        print(f"{name:<16} {c['outside']:>8} {c['chi2']:>10.2f} {c['dof']:>4} {c['p']:>8.3g}  {verdict}")
    return 0
