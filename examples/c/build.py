"""Build the resolved-rate C controller example against a generated ctr_casadi library.

    python examples/c/build.py [--out examples/c/build] [--steps 40] [--specialize]

Generates ``libctr_robot.so`` (Table 2 robot, Cosserat model) with ``ctr_casadi.codegen``,
compiles ``resolved_rate.c`` with gcc, links it to the library (rpath set), and prints the path
of the executable. Run it as ``<exe> TX TY TZ [alpha1 alpha2 alpha3 beta1 beta2 beta3]``.
"""

from __future__ import annotations

import argparse
import subprocess
from pathlib import Path

import ctr_casadi as cc

HERE = Path(__file__).resolve().parent


def build(out_dir: Path, steps_per_segment: int = 40, specialize: bool = False, compiler: str = "gcc") -> Path:
    """Generate the library and compile the controller into ``out_dir``; returns the executable."""
    out_dir = Path(out_dir)
    model = cc.CosseratModel(cc.presets.table2(), steps_per_segment=steps_per_segment)
    generated = cc.codegen.generate(model, out_dir=out_dir / "lib", name="ctr_robot", specialize=specialize)
    executable = out_dir / ("resolved_rate_spec" if specialize else "resolved_rate")
    command = [
        compiler, "-O2", "-Wall", str(HERE / "resolved_rate.c"), "-I", str(generated.directory),
        "-L", str(generated.directory), "-lctr_robot", f"-Wl,-rpath,{generated.directory}", "-lm",
        "-o", str(executable),
    ]
    subprocess.run(command, check=True)
    return executable


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--out", type=Path, default=HERE / "build")
    parser.add_argument("--steps", type=int, default=40, help="Cosserat RK4 steps per segment")
    parser.add_argument("--specialize", action="store_true", help="embed the design parameters as constants")
    args = parser.parse_args()
    print(build(args.out, args.steps, args.specialize))


if __name__ == "__main__":
    main()
