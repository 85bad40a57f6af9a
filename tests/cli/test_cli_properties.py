"""Random argument strings for ``ctr-casadi`` (hypothesis): every one ends with exit status 0, 1
or 2 and one-line messages, never a traceback. The viewer sinks (--rerun-spawn / --rerun-serve)
are left out: they start processes. A path is thinned (--stride 120) so that a valid one stays
a few solves."""

from __future__ import annotations

import contextlib
import io
import os

from hypothesis import HealthCheck, given, settings, strategies as st

from ctr_casadi.cli import main

SUBCOMMANDS = ["solve", "path", "demo-typo", "--help", ""]
OPTIONS = ["--robot", "--alpha", "--beta", "--tip-force", "--tip-moment", "--point-force", "--distributed-force",
           "--gravity", "--model", "--steps", "--pieces", "--order", "--json", "--plot", "--preset", "--stride",
           "--cold", "--csv", "--no-progress", "--alpha=0", "--alph", "-x", "--", "-h"]
VALUES = ["0", "1", "2", "3", "-1", "0.1", "0.05", "0.12", "0.07", "0.06", "1e-3", "-1e-3", "nan", "inf", "-inf",
          "1e999", "abc", "", " ", "table2", "table5", "table6-1", "table6-9", "pcs", "pcc", "cosserat",
          "out.png", "out.txt", "missing/dir/out.png", "out.csv", "\u00e9", "1,2", "0x10", "--1"]
TOKENS = st.one_of(st.sampled_from(OPTIONS), st.sampled_from(VALUES), st.text(max_size=6))


def _run(argv) -> tuple[object, str]:
    out, err = io.StringIO(), io.StringIO()
    with contextlib.redirect_stdout(out), contextlib.redirect_stderr(err):
        try:
            code = main(argv)
        except SystemExit as exit_:  # argparse's --help
            code = exit_.code
    return code, err.getvalue()


@settings(max_examples=60, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(command=st.sampled_from(SUBCOMMANDS), tokens=st.lists(TOKENS, max_size=10))
def test_random_arguments_never_print_a_traceback(command, tokens, tmp_path):
    argv = [command, *tokens] if command else tokens
    if "path" in argv:
        argv = [*argv, "--stride", "120"]
    cwd = os.getcwd()
    os.chdir(tmp_path)  # outputs (--plot, --csv) land in the test's folder
    try:
        code, err = _run(argv)
    finally:
        os.chdir(cwd)
    assert code in (0, 1, 2, None), (argv, code, err)
    assert "Traceback" not in err, (argv, err)
    if code == 2:
        assert err.count("\n") <= 1 + err.count("warning"), (argv, err)  # one line naming the problem
