"""``sysid plants [NAME]``: list the plants, or show one (channels, parameters with sources, poles)."""

from __future__ import annotations

import argparse

from plants import get_plant, plant_class, plant_names
from sysid.cli._common import Formatter, emit_json
from sysid.errors import OptionError

EXAMPLE = """examples:
  sysid plants
  sysid plants servo_cylinder --linearize
  sysid plants vapor_compression --json
"""


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("plants", help="list the rig plants or describe one", epilog=EXAMPLE, formatter_class=Formatter)
    p.add_argument("name", nargs="?", metavar="NAME", help="a plant name (omit to list them)")
    p.add_argument("--linearize", action="store_true", help="add the operating point and linearised poles")
    p.add_argument("--json", action="store_true", help="print as JSON on stdout")
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    if args.name is None and args.linearize:
        raise OptionError("--linearize needs a plant name: sysid plants NAME --linearize")
    if args.name is None:
        rows = [
            {"name": n, "title": plant_class(n).title, "states": len(plant_class(n).states),
             "inputs": [c.name for c in plant_class(n).inputs], "outputs": [c.name for c in plant_class(n).outputs]}
            for n in plant_names()
        ]
        if args.json:
            emit_json({"plants": rows})
            return 0
        print(f"{'plant':<20} {'nx':>3}  {'inputs':<24} {'outputs':<40} description")
        for r in rows:
            ins, outs = ",".join(r["inputs"]), ",".join(r["outputs"])
            print(f"{r['name']:<20} {r['states']:>3}  {ins:<24} {outs:<40} {r['title']}")
        return 0
    plant = get_plant(args.name)
    d = plant.describe(linearize=args.linearize)
    if args.json:
        emit_json(d)
        return 0
    print(f"{plant.name}: {plant.title}")
    if plant.reference:
        print(f"source: {plant.reference}")
    for kind in ("states", "inputs", "outputs"):
        print(f"\n{kind}:")
        for c in d[kind]:
            lim = c["limits"]
            rng = "" if lim == [float("-inf"), float("inf")] else f", range [{lim[0]:.4g}, {lim[1]:.4g}]"
            print(f"  {c['name']:<10} [{c['unit'] or '-'}] {c['description']}, typical +/-{c['scale']:.3g}{rng}")
    print("\n(typical: the variation a channel is scaled by where units would otherwise weigh it, as in sysid reduce)")
    if d["fast_states"]:
        print(f"\nfast states (singular perturbation): {', '.join(d['fast_states'])}")
    if d["splits"]:
        print("\nsplits (sysid reduce NAME --method spa --split SPLIT):")
        for n, sp in d["splits"].items():
            tag = " (default)" if n == d["default_split"] else ("" if sp["recommended"] else " (not recommended)")
            print(f"  {n}{tag}: slow {', '.join(sp['slow'])}; fast {', '.join(sp['fast'])}")
            if sp["note"]:
                print(f"      {sp['note']}")
    rig = d.get("rig")
    if rig:
        ck = rig["clock"]
        clock = ", ".join(f"{k} {v:g}" for k, v in ck.items()) if isinstance(ck, dict) else f"{ck:g}"
        amp = ", ".join(f"{k} +/-{v:g}" for k, v in rig["amplitude"].items())
        print(f"\nrig (sysid generate defaults): dt {rig['dt']:g} s, {rig['duration']:g} s records, PRBS {amp}, "
              f"clock {clock} s")  # fmt: skip
        for u, (x, gain) in rig["centering"].items():
            print(f"  closed loop: a centring loop {u} -= {gain:g} * ({x} - {x}0) holds {x} near its operating "
                  "value (the records are closed-loop data)")
    print("\nparameters (source 'seed NNN': the numbered source paper of PLANTS.md, named above):")
    for p in d["parameters"]:
        print(f"  {p['name']:<12} {p['value']:<14.6g} {p['unit']:<14} {p['source']}")
    if args.linearize:
        print("\noperating point:")
        for kind in ("x", "u", "y"):
            vals = ", ".join(f"{k}={v:.6g}" for k, v in d["operating_point"][kind].items())
            print(f"  {kind}: {vals}")
        print(f"  relative residual {d['operating_point']['residual']:.2e}")
        print("\nlinearised poles [1/s]:")
        for p in d["poles"]:
            im = f" {'+' if p['im'] >= 0 else '-'} {abs(p['im']):.6g}j" if p["im"] else ""
            print(f"  {p['re']:.6g}{im}   (|p| = {p['abs']:.6g} rad/s)")
    return 0
