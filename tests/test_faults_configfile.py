"""Fault suite, config files: a config named by a path or by a shipped name, from any
folder; what is not a regular file refused by name before it is read (issue 22, items 16
and 17; issue 23, packaging; docs/reliability.md, docs/config.md)."""

from __future__ import annotations

import io
import os
import subprocess
import sys
import tomllib
from pathlib import Path

import pytest

from fem import config, configfile
from studies import console
from studies import run as run_mod

ROOT = Path(__file__).resolve().parents[1]
DATA = ROOT / "data"  # the repository's copies, which the shipped names must give
SHORT = ["solver.t_end=0.01", "mesh.elements_per_span=4"]


def _one_line_error(err: str) -> str:
    assert err.startswith("error: ") and err.count("\n") == 1, err
    assert "Traceback" not in err
    return err


def _run(args: list[str], capsys) -> tuple[int, str, str]:
    try:
        code = run_mod.main(args)
    except SystemExit as exc:
        code = exc.code
    out, err = capsys.readouterr()
    return code, out, err


# ------------------------------------------------------------ names and shipped configs


def test_every_repository_config_is_shipped_under_its_name():
    expected = {"paper"} | {f"examples/{p.stem}" for p in (DATA / "examples").glob("*.toml")}
    names = configfile.shipped()
    assert set(names) == expected
    for name, path in names.items():
        assert path.read_bytes() == (DATA / f"{name}.toml").read_bytes()


def test_the_package_data_globs_take_every_shipped_file():
    """pyproject's package-data is what a wheel holds: a config the globs miss would be
    listed in the checkout and missing after `pip install .`."""
    import fnmatch

    globs = tomllib.loads((ROOT / "pyproject.toml").read_text())["tool"]["setuptools"][
        "package-data"
    ]["fem"]
    for path in configfile.shipped().values():
        rel = path.relative_to(configfile.SHIPPED.parent).as_posix()
        assert any(fnmatch.fnmatch(rel, g) and rel.count("/") == g.count("/") for g in globs)


@pytest.mark.parametrize(
    ("name", "file"),
    [
        ("paper", "paper.toml"),
        ("paper.toml", "paper.toml"),
        ("examples/tip_mass", "examples/tip_mass.toml"),
        ("examples/tip_mass.toml", "examples/tip_mass.toml"),
    ],
)
def test_a_shipped_name_is_found_from_any_folder(name, file, tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    assert config.load(name) == config.load(DATA / file)


def test_a_path_that_exists_is_used_before_a_shipped_name(tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    text = (DATA / "paper.toml").read_text().replace("mass = 1200", "mass = 999", 1)
    assert "mass = 999" in text  # the replacement took (the vehicle's mass)
    (tmp_path / "paper.toml").write_text(text)
    assert config.load("paper.toml").vehicle.mass == 999.0  # the file here
    assert config.load("paper").vehicle.mass == 1200.0  # no file "paper": the shipped one


def test_the_default_run_works_from_any_folder(tmp_path, monkeypatch, capsys):
    """The default --config was data/paper.toml, found only from the checkout."""
    monkeypatch.chdir(tmp_path)
    args = ["--out", "x.h5", "--quiet", *[a for s in SHORT for a in ("--set", s)]]
    code, out, err = _run(args, capsys)
    assert code == 0, err
    assert "wrote x.h5:run" in out and (tmp_path / "x.h5").is_file()


def test_an_unknown_name_lists_the_shipped_ones(tmp_path, monkeypatch, capsys):
    monkeypatch.chdir(tmp_path)
    code, _, err = _run(["--config", "papr", "--out", "x.h5"], capsys)
    assert code == 2
    _one_line_error(err)
    assert "config file not found: papr" in err
    for name in configfile.shipped():
        assert name in err
    assert not (tmp_path / "x.h5").exists()


def test_the_sweep_names_a_missing_base_not_a_case(tmp_path, monkeypatch, capsys):
    """The sweep loaded its base once per case and said "case load.speed=1: ..."."""
    from studies import sweep

    monkeypatch.chdir(tmp_path)
    code = sweep.main(["--config", "nowhere", "--grid", "load.speed=1", "--quiet"])
    err = _one_line_error(capsys.readouterr().err)
    assert code == 2
    assert "config file not found: nowhere" in err and "case" not in err


# ------------------------------------------------------------------ item 16: the BOM


def test_a_utf8_byte_order_mark_is_accepted(tmp_path):
    """Notepad's UTF-8 starts with EF BB BF; tomllib took it for a statement at line 1,
    column 1."""
    bom = tmp_path / "bom.toml"
    bom.write_bytes(b"\xef\xbb\xbf" + (DATA / "paper.toml").read_bytes())
    assert config.load(bom) == config.load(DATA / "paper.toml")


def test_utf16_is_refused_naming_the_encoding(tmp_path, capsys):
    utf16 = tmp_path / "utf16.toml"
    utf16.write_bytes((DATA / "paper.toml").read_text().encode("utf-16"))  # with its BOM
    code, _, err = _run(["--config", str(utf16), "--out", str(tmp_path / "x.h5")], capsys)
    assert code == 2
    _one_line_error(err)
    assert str(utf16) in err and "it is UTF-16: save it as UTF-8" in err


# ------------------------------------------- item 17: what is not a regular file, by name


def _special(tmp_path: Path, kind: str) -> tuple[str, str]:
    """A --config of ``kind`` and the words its refusal must hold."""
    if kind == "fifo":
        os.mkfifo(tmp_path / "fifo.toml")
        return str(tmp_path / "fifo.toml"), "is a named pipe (FIFO), not a regular file"
    if kind == "loop":
        (tmp_path / "a.toml").symlink_to(tmp_path / "b.toml")
        (tmp_path / "b.toml").symlink_to(tmp_path / "a.toml")
        return str(tmp_path / "a.toml"), "is a symlink loop"
    if kind == "self loop":
        (tmp_path / "self.toml").symlink_to("self.toml")
        return str(tmp_path / "self.toml"), "is a symlink loop"
    if kind == "loop in a folder":
        (tmp_path / "d").symlink_to("d")
        return str(tmp_path / "d" / "c.toml"), "is a symlink loop"
    if kind == "broken symlink":
        (tmp_path / "gone.toml").symlink_to(tmp_path / "removed.toml")
        return str(tmp_path / "gone.toml"), f"is a broken symlink (to {tmp_path}/removed.toml)"
    if kind == "directory":
        (tmp_path / "configs").mkdir()
        return str(tmp_path / "configs"), "is a directory, not a regular file"
    if kind == "/dev/zero":
        return "/dev/zero", "is a character device, not a regular file"
    if kind == "too large":
        big = tmp_path / "big.toml"
        with big.open("wb") as fh:  # sparse: 11 MB that take no disk
            fh.truncate(11 * 2**20)
        return str(big), "is 11.0 MB: a config is at most 10.0 MB"
    raise AssertionError(kind)


KINDS = [
    "fifo",
    "loop",
    "self loop",
    "loop in a folder",
    "broken symlink",
    "directory",
    "/dev/zero",
    "too large",
]


@pytest.mark.parametrize("kind", KINDS)
def test_a_config_that_is_not_a_regular_file_is_named_for_what_it_is(kind, tmp_path):
    """All were "config file not found".  In a child process with a timeout: reading
    /dev/zero never ends and opening a FIFO waits for a writer, which would hang the
    suite rather than fail it."""
    spec, words = _special(tmp_path, kind)
    out = tmp_path / "x.h5"
    r = subprocess.run(
        [sys.executable, "-m", "studies.run", "--config", spec, "--out", str(out), "--quiet"],
        cwd=ROOT,
        capture_output=True,
        text=True,
        timeout=120,  # the imports take ~2 s; a read of /dev/zero would take forever
    )
    assert r.returncode == 2, r.stderr
    _one_line_error(r.stderr)
    assert words in r.stderr and "not found" not in r.stderr
    assert not out.exists()


def test_dev_stdin_that_is_a_pipe_is_refused_and_dash_is_offered(tmp_path):
    r = subprocess.run(
        [sys.executable, "-m", "studies.run", "--config", "/dev/stdin", "--out", "x.h5"],
        cwd=tmp_path,
        input="[load]\nspeed = 1\n",
        capture_output=True,
        text=True,
        timeout=120,
        env=dict(os.environ, PYTHONPATH=str(ROOT)),
    )
    assert r.returncode == 2
    _one_line_error(r.stderr)
    assert "standard input, here a named pipe (FIFO)" in r.stderr
    assert "`--config -` reads standard input" in r.stderr
    assert not (tmp_path / "x.h5").exists()


def test_a_file_that_grows_past_the_limit_after_its_check_is_not_read_whole(tmp_path):
    """The size is checked before the file is opened and the read stops at the limit:
    a log still being written, or a pseudo-file whose size says 0."""
    big = tmp_path / "log.toml"
    big.write_bytes(b"# " + b"x" * 100 + b"\n")
    path = configfile.resolve(big)
    with big.open("ab") as fh:
        fh.truncate(configfile.MAX_BYTES + 10)
    with pytest.raises(configfile.ConfigFileError, match="holds more than 10.0 MB"):
        with path.open("rb") as fh:
            configfile._read_bounded(fh, f"config file {path}")


# ------------------------------------------------------------------ `-`: standard input


def _stdin(monkeypatch, data: bytes) -> None:
    monkeypatch.setattr(sys, "stdin", io.TextIOWrapper(io.BytesIO(data)))


def test_dash_reads_the_config_from_standard_input(tmp_path, monkeypatch, capsys):
    monkeypatch.chdir(tmp_path)
    text = (DATA / "examples" / "tip_mass.toml").read_bytes()
    _stdin(monkeypatch, text)
    args = ["--config", "-", "--out", "x.h5", "--quiet", "--set", "solver.t_end=0.01"]
    code, out, err = _run(args, capsys)
    assert code == 0, err
    import h5py

    with h5py.File(tmp_path / "x.h5", "r") as f:  # the run's own record of its config
        recorded = config.from_dict(tomllib.loads(f["run"].attrs["config"]))
    assert recorded == config.load(DATA / "examples" / "tip_mass.toml", ["solver.t_end=0.01"])


def test_dash_names_standard_input_in_a_toml_error(tmp_path, monkeypatch, capsys):
    monkeypatch.chdir(tmp_path)
    _stdin(monkeypatch, b"[load\n")
    code, _, err = _run(["--config", "-", "--out", "x.h5", "--quiet"], capsys)
    assert code == 2
    _one_line_error(err)
    assert "standard input: not valid TOML" in err
    assert not (tmp_path / "x.h5").exists()


def test_dash_is_refused_where_a_study_reads_its_config_more_than_once(
    tmp_path, monkeypatch, capsys
):
    """A study loads its base once per case (and in its workers): a second read of
    standard input would find it empty and run the defaults."""
    from studies import convergence

    monkeypatch.chdir(tmp_path)
    code = convergence.main(["--config", "-", "--quick", "--quiet", "--out", "c.h5"])
    err = _one_line_error(capsys.readouterr().err)
    assert code == 2
    assert "config '-' (standard input) is read by studies.run" in err


def test_standard_input_over_the_limit_is_refused():
    stream = io.BytesIO(b"#" * (configfile.MAX_BYTES + 1))
    with pytest.raises(configfile.ConfigFileError, match="standard input holds more than"):
        configfile.read_stream(stream)
    assert stream.tell() == configfile.MAX_BYTES + 1  # it stopped there, not at the end


# ------------------------------------------------------------- the cableloop command


def _version() -> str:
    return tomllib.loads((ROOT / "pyproject.toml").read_text())["project"]["version"]


def test_cableloop_version(capsys):
    assert console.main(["--version"]) == 0
    assert capsys.readouterr().out == f"cableloop {_version()}\n"


def test_every_study_has_version(capsys):
    code, out, _ = _run(["--version"], capsys)
    assert code == 0 and out == f"cableloop {_version()}\n"


def test_the_console_script_is_declared():
    scripts = tomllib.loads((ROOT / "pyproject.toml").read_text())["project"]["scripts"]
    module, func = scripts["cableloop"].split(":")
    assert module == "studies.console" and callable(getattr(console, func))


@pytest.mark.parametrize("command", list(console.COMMANDS))
def test_cableloop_command_help_is_the_studys_under_its_name(command, capsys):
    assert console.main([command, "--help"]) == 0
    out = capsys.readouterr().out
    assert out.startswith(f"usage: cableloop {command} ")
    assert "--version" in out


def test_cableloop_run_is_studies_run(tmp_path, monkeypatch, capsys):
    monkeypatch.chdir(tmp_path)
    sets = [a for s in SHORT for a in ("--set", s)]
    assert console.main(["run", "--config", "examples/tip_mass", "--out", "x.h5", *sets]) == 0
    assert "wrote x.h5:run" in capsys.readouterr().out
    code = console.main(["run", "--quik"])
    err = _one_line_error(capsys.readouterr().err)
    assert code == 2 and "(see cableloop run --help)" in err
    code, _, err = _run(["--quik"], capsys)  # the name is not left behind
    assert code == 2 and "(see python -m studies.run --help)" in err


def test_cableloop_help_lists_every_command_in_one_line(capsys):
    assert console.main(["--help"]) == 0
    out = capsys.readouterr().out
    for command in console.COMMANDS:
        (line,) = [s for s in out.splitlines() if s.startswith(f"  {command} ")]
        assert len(line.split(None, 1)[1]) > 10  # a description follows


@pytest.mark.parametrize(
    ("args", "words"),
    [([], "give a command: run, paper"), (["runn"], "unknown command 'runn'")],
)
def test_cableloop_without_a_known_command_is_one_line(args, words, capsys):
    assert console.main(args) == 2
    err = _one_line_error(capsys.readouterr().err)
    assert words in err


def test_a_sweep_by_shipped_name_records_the_shipped_file(tmp_path, monkeypatch):
    """The index kept the base's text with Path(base).read_text(): a name is no path."""
    import h5py

    from studies import sweep

    monkeypatch.chdir(tmp_path)
    cfg = sweep.SweepConfig(
        grid=(("load.speed", ("1",)),),
        overrides=('system.model="paper"', "solver.t_end=0.01"),
        out="s",
        workers=1,
        progress=False,
    )
    assert cfg.base == "paper"  # the default, as --config's
    sweep.run(cfg)
    with h5py.File(tmp_path / "s" / "sweep.h5", "r") as f:
        assert f.attrs["base_config"] == (DATA / "paper.toml").read_text()
        assert f.attrs["base_config_file"] == str(configfile.SHIPPED / "paper.toml")
