"""Build the resolved-rate C controller example against an exported ctr_casadi library.

    python examples/c/build.py [--out examples/c/build] [--steps 40] [--specialize]

Exports the Table 2 robot's Cosserat model with ``ctr_casadi.codegen.export`` into
``<out>/robot/`` (``<out>/robot_spec/`` with ``--specialize``: the design parameters embedded),
compiles its C into the static library ``libctr_robot.a`` there (skipped when the exported C did
not change), links ``resolved_rate.c`` against it, and prints the path of the executable. Run it
as ``<exe> TX TY TZ [alpha1 alpha2 alpha3 beta1 beta2 beta3]`` (m, rad).
"""

from __future__ import annotations

import argparse
import hashlib
import subprocess
from pathlib import Path

import ctr_casadi as cc
from ctr_casadi.policy.settings import resolve_cflags

HERE = Path(__file__).resolve().parent
NAME = "ctr_robot"
#: Flags of the exported library's object (``$CTR_CASADI_CFLAGS`` overrides, as for every build).
LIBRARY_CFLAGS = ("-O3",)


def _digest(path: Path) -> str | None:
    return hashlib.sha256(path.read_bytes()).hexdigest() if path.is_file() else None


def static_library(directory: Path, compiler: str) -> Path:
    """``lib<NAME>.a`` of the exported ``<NAME>.c`` in ``directory``."""
    flags = [f for f in resolve_cflags(None, LIBRARY_CFLAGS) if f not in ("-shared", "-fPIC")]
    subprocess.run([compiler, *flags, "-c", f"{NAME}.c", "-o", f"{NAME}.o"], cwd=directory, check=True)
    subprocess.run(["ar", "rcs", f"lib{NAME}.a", f"{NAME}.o"], cwd=directory, check=True)
    return directory / f"lib{NAME}.a"


def build(out_dir: Path, steps_per_segment: int = 40, specialize: bool = False, compiler: str = "gcc") -> Path:
    """Export the model, compile its library and the controller into ``out_dir``; returns the
    executable."""
    out_dir = Path(out_dir)
    model = cc.CosseratModel(cc.presets.table2(), steps_per_segment=steps_per_segment)
    directory = out_dir / ("robot_spec" if specialize else "robot")
    source, library = directory / f"{NAME}.c", directory / f"lib{NAME}.a"
    before = _digest(source)
    cc.codegen.export(model, directory, name=NAME, settings=cc.codegen.CodegenSettings(specialize=specialize),
                      loads=cc.presets.table3_loads())
    if not (library.is_file() and before == _digest(source)):
        static_library(directory, compiler)
    executable = out_dir / ("resolved_rate_spec" if specialize else "resolved_rate")
    subprocess.run([compiler, "-O2", "-Wall", str(HERE / "resolved_rate.c"), "-I", str(directory), str(library),
                    "-lm", "-o", str(executable)], check=True)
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
