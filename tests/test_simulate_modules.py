"""The ``python -m theograph.simulate.<name> OUT_DIR`` modules: usage for --help, a one-line error (exit code 2)
for a bad argument, and never a project written into a folder named after an option."""

import importlib
import pkgutil
import subprocess
import sys

import pytest

import theograph.simulate

MODULES = [f"theograph.simulate.{m.name}" for m in pkgutil.iter_modules(theograph.simulate.__path__)
           if hasattr(importlib.import_module(f"theograph.simulate.{m.name}"), "main")]


def test_the_modules_with_a_command_line_are_found():
    assert {"theograph.simulate.close_range", "theograph.simulate.joint"} <= set(MODULES)


@pytest.mark.parametrize("module", MODULES)
def test_help_prints_the_usage_and_writes_nothing(module, tmp_path, monkeypatch, capsys):
    monkeypatch.chdir(tmp_path)
    for flag in ("--help", "-h"):
        assert importlib.import_module(module).main([flag]) == 0
        out = capsys.readouterr().out
        assert out.startswith(f"usage: python -m {module} ") and "OUT_DIR" in out
    assert list(tmp_path.iterdir()) == []


@pytest.mark.parametrize("argv", [["--bogus", "out"], [], ["a", "b"]])
@pytest.mark.parametrize("module", MODULES)
def test_a_bad_argument_is_one_line_with_exit_code_2(module, argv, tmp_path, monkeypatch, capsys):
    monkeypatch.chdir(tmp_path)
    assert importlib.import_module(module).main(argv) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and err.startswith("theograph: error: ") and f"python -m {module} --help" in err
    assert list(tmp_path.iterdir()) == []


def test_an_output_folder_that_is_a_file_is_one_line_with_exit_code_2(tmp_path, capsys):
    from theograph.simulate import close_range

    (tmp_path / "taken").write_text("")
    assert close_range.main([str(tmp_path / "taken")]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "taken" in err


def test_run_with_python_m_the_help_exits_0(tmp_path):
    run = subprocess.run([sys.executable, "-m", "theograph.simulate.close_range", "--help"], cwd=tmp_path,
                         capture_output=True, text=True, timeout=120)
    assert run.returncode == 0 and run.stdout.startswith("usage: ")
    assert list(tmp_path.iterdir()) == []
