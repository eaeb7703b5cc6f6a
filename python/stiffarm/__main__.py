"""Command line: ``python -m stiffarm reproduce --out DIR`` (also ``stiffarm reproduce``) and
``python -m stiffarm demo``."""

from __future__ import annotations

import argparse
import pathlib
import sys
from typing import Optional, Sequence

import numpy as np

from ._arm import Arm
from ._core import Model

FIG3_STIFFNESS = (1.93, 0.83, 0.62, 0.50, 0.60, 0.60)  # N/mm, springs v = 1..6 (Fig. 3)


def demo(steps: int = 11) -> str:
    """The paper's Fig. 3 segment contracted from 31 to 11 mm: a table of its tip pose."""
    arm = Arm(n_segments=1, n_springs=6, rest_length=31.0, spring_radius=25.0, plate_radius=63.0)
    tendon = np.linspace(31.0, 11.0, steps)
    # One call, the whole sweep, in the paper's model (its Fig. 3).
    pose = arm.forward(np.array(FIG3_STIFFNESS), tendon, model=Model.paper())
    inclination = np.degrees(np.arccos(pose.position[:, 2] / pose.segment_lengths[:, 0]))
    lines = [
        "stiffarm demo: the paper's Fig. 3 segment (R = 25 mm, R_o = 63 mm, l0 = 31 mm)",
        f"stiffness k_1..k_6 = {list(FIG3_STIFFNESS)} N/mm (spring 1 on +x, 60 deg apart)",
        "",
        f"{'tendon mm':>10} {'x mm':>9} {'y mm':>9} {'z mm':>9} {'tilt deg':>9} "
        f"{'force N':>9} {'energy Nmm':>11}  limit",
    ]
    for j in range(steps):
        x, y, z = pose.position[j] + 0.0  # + 0.0 prints -0.0 as 0.0
        lines.append(
            f"{tendon[j]:10.2f} {x:9.4f} {y:9.4f} {z:9.4f} {inclination[j]:9.4f} "
            f"{pose.tendon_force[j]:9.4f} {pose.energy[j]:11.4f}  "
            f"{'yes' if pose.at_limit[j, 0] else 'no'}"
        )
    lines.append("")
    azimuth = float(np.degrees(np.arctan2(pose.position[-1, 1], pose.position[-1, 0])) % 360)
    lines.append(
        f"The tip bends towards the soft springs (-x, azimuth {azimuth:.0f} deg); 'limit'"
        " marks the plate-collision limit of Eq. 3 (tip projected radially onto it, as"
        " in the paper). 'force' is the tendon tension -dE/dl_t."
    )
    return "\n".join(lines)


def _steps(text: str) -> int:
    """``--steps``: an integer from 2 to 10000."""
    try:
        steps = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected an integer, got {text!r}") from None
    if not 2 <= steps <= 10_000:
        raise argparse.ArgumentTypeError(f"got {steps}, allowed: 2 to 10000")
    return steps


def main(argv: Optional[Sequence[str]] = None) -> int:
    parser = argparse.ArgumentParser(prog="python -m stiffarm", description=__doc__)
    commands = parser.add_subparsers(dest="command")
    run_reproduce = commands.add_parser(
        "reproduce", help="regenerate the paper's figures as PNG and print a comparison table"
    )
    run_reproduce.add_argument(
        "--out", default="stiffarm-figures", help="output folder (default ./stiffarm-figures)"
    )
    run_demo = commands.add_parser("demo", help="print the Fig. 3 segment's tendon sweep")
    run_demo.add_argument(
        "--steps", type=_steps, default=11, help="tendon lengths, 2 to 10000 (default 11)"
    )
    args = parser.parse_args(argv)
    if args.command == "reproduce":
        from ._reproduce import format_table, reproduce

        try:
            __import__("matplotlib")
        except ImportError:
            print(
                "stiffarm reproduce needs matplotlib: pip install 'stiffarm[plot]'", file=sys.stderr
            )
            return 2

        out = pathlib.Path(args.out)
        if out.exists() and not out.is_dir():
            print(f"stiffarm reproduce: --out {out} exists and is not a folder", file=sys.stderr)
            return 2
        try:
            rows = reproduce(out, progress=print)
        except OSError as error:  # read-only, full disk, permissions
            print(f"stiffarm reproduce: cannot write to {out}: {error}", file=sys.stderr)
            return 1
        print()
        print(format_table(rows))
        print(f"\nFigures and summary.md written to {args.out}")
        return 0
    if args.command in (None, "demo"):
        print(demo(getattr(args, "steps", 11)))
        return 0
    parser.error(f"unknown command {args.command!r}")  # pragma: no cover
    return 2


if __name__ == "__main__":
    sys.exit(main())
