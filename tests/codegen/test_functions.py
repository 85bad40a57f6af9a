"""compile_functions: named Functions compiled once through the build cache, loaded back, and the
VM where there is no compiler."""

import warnings

import casadi as ca
import numpy as np
import pytest

from ctr_casadi.codegen import functions as compiled_functions
from ctr_casadi.codegen.functions import CompiledFunctions, FunctionBuildSettings, compile_functions

from .processes import RACE_PRELUDE, assert_overlapped, run_at_once


def probe_functions() -> dict:
    x = ca.MX.sym("x", 2)
    return {"value": ca.Function("f", [x], [ca.sin(x) * x[0]], ["x"], ["y"]),
            "square": ca.Function("g", [x], [ca.dot(x, x)], ["x"], ["s"])}


@pytest.mark.parametrize("field, value", [("backend", "gpu"), ("optimization", "fast"), ("cflags", "-O2 -g"),
                                          ("compiler", ""), ("build_dir", 3)])
def test_settings_reject_invalid_fields(field, value):
    with pytest.raises(ValueError, match=field):
        FunctionBuildSettings(**{field: value})


def test_flags_come_from_the_optimization_setting_unless_overridden(monkeypatch):
    monkeypatch.delenv("CTR_CASADI_CFLAGS", raising=False)
    assert FunctionBuildSettings().resolved_cflags() == ("-O1", "-fPIC", "-shared")
    assert FunctionBuildSettings(optimization="-O2").resolved_cflags()[0] == "-O2"
    monkeypatch.setenv("CTR_CASADI_CFLAGS", "-O0 -fPIC -shared")
    assert FunctionBuildSettings().resolved_cflags() == ("-O0", "-fPIC", "-shared")
    assert FunctionBuildSettings(cflags=("-O3", "-fPIC", "-shared")).resolved_cflags()[0] == "-O3"


def test_compiled_once_then_loaded_from_the_cache(tmp_path):
    settings = FunctionBuildSettings(build_dir=str(tmp_path), optimization="-O0")
    if settings.resolved_compiler() is None:
        pytest.skip("no C compiler")
    first = compile_functions("probe", probe_functions(), settings)
    second = compile_functions("probe", probe_functions(), settings)
    assert first.backend == "c" and first.rebuilt and not second.rebuilt
    assert first.build.library == second.build.library and first.build.library.is_file()
    assert [p.name for p in tmp_path.iterdir()] == [first.build.directory.name]  # no staging folder left
    assert not (first.build.directory / "probe_controller.h").exists()  # no controller calls it
    reference = probe_functions()
    for role in ("value", "square"):
        assert second.functions[role].name() == f"probe_{role}"
        assert np.allclose(np.asarray(second.functions[role]([0.3, 2.0])), np.asarray(reference[role]([0.3, 2.0])))
    assert second.summary()["compile_time_s"] > 0


def test_vm_backend_and_the_one_warning_without_a_compiler(monkeypatch, tmp_path):
    given = probe_functions()
    vm = compile_functions("probe", given, FunctionBuildSettings(backend="vm"))
    assert vm.backend == "vm" and vm.functions["value"] is given["value"] and not vm.rebuilt
    monkeypatch.setattr(compiled_functions, "find_compiler", lambda preferred=None: None)
    monkeypatch.setattr(compiled_functions, "_warned_no_compiler", False)
    with pytest.warns(RuntimeWarning, match="virtual machine"):
        first = compile_functions("probe", given, FunctionBuildSettings(build_dir=str(tmp_path)))
    with warnings.catch_warnings():
        warnings.simplefilter("error")  # the second library falls back silently
        second = compile_functions("other", given, FunctionBuildSettings(build_dir=str(tmp_path)))
    assert isinstance(first, CompiledFunctions) and first.backend == second.backend == "vm"
    assert list(tmp_path.iterdir()) == []
    with pytest.raises(RuntimeError, match="no C compiler"):
        compile_functions("probe", given, FunctionBuildSettings(backend="c"))


def test_names_must_be_c_identifiers():
    with pytest.raises(ValueError, match="C identifiers"):
        compile_functions("my-lib", probe_functions(), FunctionBuildSettings(backend="vm"))
    with pytest.raises(ValueError, match="C identifiers"):
        compile_functions("lib", {"no good": probe_functions()["value"]}, FunctionBuildSettings(backend="vm"))


BUILD = RACE_PRELUDE + """
import json, sys
import casadi as ca
from ctr_casadi.codegen.functions import FunctionBuildSettings, compile_functions
x = ca.MX.sym("x", 2)
built = compile_functions("race", {"f": ca.Function("f", [x], [ca.exp(x) * x[1]])},
                          FunctionBuildSettings(build_dir=sys.argv[1], optimization="-O0"))
print(json.dumps({"directory": str(built.build.directory), "rebuilt": built.rebuilt,
                  "value": float(built.functions["f"]([0.5, 2.0])[0]), "compiles": COMPILES}))
"""


def test_two_processes_compiling_at_once_leave_one_build(tmp_path):
    if FunctionBuildSettings().resolved_compiler() is None:
        pytest.skip("no C compiler")
    out, barrier = tmp_path / "builds", tmp_path / "barrier"
    barrier.mkdir()
    results = run_at_once(BUILD, str(out), barrier=barrier)
    # both compiled the library, at the same time: the race happened
    assert [len(r["compiles"]) for r in results] == [1, 1]
    assert_overlapped([r["compiles"][0] for r in results])
    assert len(list(out.iterdir())) == 1 and len({r["directory"] for r in results}) == 1
    assert sorted(r["rebuilt"] for r in results) == [False, True]  # one published, one reused
    assert all(r["value"] == pytest.approx(np.exp(0.5) * 2.0) for r in results)
