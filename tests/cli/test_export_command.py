"""``ctr-casadi export``: the folder of ``cc.codegen.export`` from the command line; bad options
are one line on stderr, exit 2, and nothing written."""

import pytest

from ctr_casadi.cli import main
from ctr_casadi.codegen.export import export_files


def test_export_writes_the_folder_and_says_how_to_build_it(tmp_path, capsys):
    out = tmp_path / "robot"
    code = main(["export", "--robot", "table5", "--model", "pcs", "--pieces", "1", "--point-force-slots", "0",
                 "--name", "my_robot", "-o", str(out)])
    printed = capsys.readouterr().out
    assert code == 0
    assert sorted(p.name for p in out.iterdir()) == sorted(export_files("my_robot"))  # no library without --compile
    assert "pcs model of table5 (2 tubes)" in printed and f"cmake -S {out} -B {out}/build" in printed
    header = (out / "my_robot_controller.h").read_text()
    assert "#define MY_ROBOT_N_W 15" in header  # 2 tubes, no point-force slot: 6 + 3 + 3 + 3


@pytest.mark.parametrize("arguments, message", [
    (["--name", "9lives"], "--name must be a C identifier"),
    (["--point-force-slots", "-1"], "--point-force-slots must be an integer >= 0"),
    (["--model", "cosserat", "--steps", "0"], "--steps must be an integer"),
    (["--robot", "table9"], "--robot"),
])
def test_bad_options_are_one_line_and_write_nothing(tmp_path, capsys, arguments, message):
    out = tmp_path / "robot"
    assert main(["export", *arguments, "-o", str(out)]) == 2
    error = capsys.readouterr().err
    assert error.count("\n") == 1 and message in error
    assert not out.exists()


def test_output_that_is_a_file_is_refused(tmp_path, capsys):
    (tmp_path / "file").write_text("")
    assert main(["export", "-o", str(tmp_path / "file")]) == 2
    assert "--output must be a folder" in capsys.readouterr().err
