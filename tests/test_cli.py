"""The command line: defaults in --help, --version, rant run / config show, presets, config
errors said as the flag typed, rant report on the committed results, progress output."""

from __future__ import annotations

import csv
import io
import shutil
import tomllib
from importlib import resources
from pathlib import Path

import pytest

from rant.app import launch_cmd, rant_cmd
from rant.core import config as config_mod
from rant.core.config import ConfigError, load_config

ROOT = Path(__file__).resolve().parents[1]
COMMITTED = sorted(p.parent for p in (ROOT / "docs" / "results").glob("*/*/runs.csv"))


def _exit(fn, argv: list[str], capsys: pytest.CaptureFixture[str]) -> tuple[int, str, str]:
    with pytest.raises(SystemExit) as exc:
        fn(argv)
    out = capsys.readouterr()
    return int(exc.value.code or 0), out.out, out.err


def test_help_shows_defaults(capsys: pytest.CaptureFixture[str]) -> None:
    _, out, _ = _exit(launch_cmd.main, ["--help"], capsys)
    flat = " ".join(out.split())
    assert "team size (run.robots; default 5)" in flat
    assert "(run.duration_s; default 600.0 s)" in flat and "default clear" in flat
    for argv in (["run", "--help"], ["experiment", "--help"], ["config", "show", "--help"]):
        code, out, _ = _exit(rant_cmd.main, argv, capsys)
        assert code == 0 and "--preset" in out, argv
    _, out, _ = _exit(rant_cmd.main, ["experiment", "--help"], capsys)
    assert "(default: 5)" in out and "--scheduler" in out  # --seeds


def test_version(capsys: pytest.CaptureFixture[str]) -> None:
    from rant.provenance import version

    for fn in (launch_cmd.main, rant_cmd.main):
        code, out, _ = _exit(fn, ["--version"], capsys)
        assert code == 0 and out.startswith(f"rant {version()}")


def test_config_show_prints_a_loadable_resolved_config(
        tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    assert rant_cmd.main(["config", "show", "--set", "run.robots=3",
                          "--set", "agent.pf.alpha=0.9"]) == 0
    text = capsys.readouterr().out
    (tmp_path / "c.toml").write_text(text)
    cfg = load_config(tmp_path / "c.toml")
    assert cfg == load_config(None, ["run.robots=3", "agent.pf.alpha=0.9"])
    assert cfg.run.robots == 3 and cfg.agent.pf.alpha == 0.9


def test_every_value_of_the_paper_preset_names_its_fitted_target() -> None:
    """Each key of presets/paper.toml is a known key, differs from the default, and its line
    says what it was fitted to (or why it is there), as issue 12 asks."""
    text = resources.files("rant.core").joinpath("presets/paper.toml").read_text()
    data = tomllib.loads(text)
    cfg, base = load_config(preset="paper"), load_config()
    assert cfg != base
    lines = {ln.split("=")[0].strip(): ln for ln in text.splitlines()
             if "=" in ln and not ln.lstrip().startswith("#")}
    for section, table in data.items():
        for sub, value in _leaves(table):
            key = sub.split(".")[-1]
            assert key in lines, f"{section}.{sub}"
            line = lines[key]
            assert "fitted to" in line or "paper" in line or "below" in line, line
            got = _get(cfg, f"{section}.{sub}")
            assert got == value and got != _get(base, f"{section}.{sub}"), (section, sub)


def _leaves(table: dict, prefix: str = "") -> list:
    out = []
    for k, v in table.items():
        if isinstance(v, dict):
            out += _leaves(v, f"{prefix}{k}.")
        else:
            out.append((f"{prefix}{k}", v))
    return out


def _get(cfg: object, dotted: str) -> object:
    for part in dotted.split("."):
        cfg = getattr(cfg, part)
    return cfg


def test_preset_order_defaults_preset_config_set(tmp_path: Path,
                                                 monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setattr(config_mod, "available_presets", lambda: ["demo", "paper"])
    real = config_mod.preset_dict
    monkeypatch.setattr(config_mod, "preset_dict", lambda name: (
        {"run": {"robots": 7, "seed": 9, "weather": "fog"}} if name == "demo" else real(name)))
    (tmp_path / "user.toml").write_text("[run]\nrobots = 8\nseed = 10\n")
    cfg = load_config(tmp_path / "user.toml", ["run.robots=2"], preset="demo")
    assert (cfg.run.robots, cfg.run.seed, cfg.run.weather) == (2, 10, "fog")
    assert load_config(preset="demo").run.robots == 7


def test_unknown_preset_exits_2_listing_the_known_ones(
        capsys: pytest.CaptureFixture[str]) -> None:
    with pytest.raises(ConfigError, match=r"available: paper"):
        load_config(preset="nope")
    for fn, argv in ((rant_cmd.main, ["config", "show", "--preset", "nope"]),
                     (launch_cmd.main, ["--preset", "nope"]),
                     (rant_cmd.main, ["experiment", "weather", "--preset", "nope"])):
        code, _, err = _exit(fn, argv, capsys)
        assert code == 2 and "unknown preset 'nope'" in err and "paper" in err, argv


@pytest.mark.parametrize("argv, said, hidden", [
    (["--robots", "600"], "--robots 600: must be between 1 and 500", "run.robots"),
    (["--robots", "0"], "--robots 0: must be at least 1", "run.robots"),
    (["--duration", "0"], "--duration 0.0: must be positive", "run.duration_s"),
    (["--seed", "-1"], "--seed -1: must be a non-negative integer", "run.seed"),
    (["--radio-loss", "1.5"], "--radio-loss 1.5: must be in [0, 1)", "radio_loss'"),
    (["--set", "run.robots=0"], "--set run.robots=0: 'run.robots' must be between", None),
    (["--set", "run.bogus=1"], "--set run.bogus=1: unknown key 'run.bogus'", None),
])
def test_config_errors_name_the_flag_typed(argv: list[str], said: str, hidden: str | None,
                                           capsys: pytest.CaptureFixture[str]) -> None:
    for fn, prefix in ((launch_cmd.main, []), (rant_cmd.main, ["run"])):
        code, _, err = _exit(fn, [*prefix, *argv], capsys)
        assert code == 2 and said in err, (prefix, err)
        if hidden:
            assert hidden not in err.split("error:")[-1]


def test_experiment_errors_name_the_flag(capsys: pytest.CaptureFixture[str]) -> None:
    code, _, err = _exit(rant_cmd.main, ["experiment", "weather", "--set", "run.robots=600"],
                         capsys)
    assert code == 2 and "--set run.robots=600:" in err
    code, _, err = _exit(rant_cmd.main, ["experiment", "weather", "--in-process",
                                         "--scheduler", "tcp://127.0.0.1:1"], capsys)
    assert code == 2 and "give one" in err


def test_committed_runs_csv_paths_are_relative() -> None:
    assert COMMITTED
    for folder in COMMITTED:
        with (folder / "runs.csv").open(newline="") as fh:
            dirs = [row["run_dir"] for row in csv.DictReader(fh)]
        assert dirs and all(d.startswith("runs/") for d in dirs), folder


@pytest.mark.parametrize("folder", COMMITTED, ids=[f"{p.parent.name}/{p.name}" for p in COMMITTED])
def test_rant_report_rerenders_every_committed_folder(folder: Path, tmp_path: Path,
                                                      capsys: pytest.CaptureFixture[str]) -> None:
    copy = tmp_path / folder.name
    shutil.copytree(folder, copy)
    (copy / "report.md").unlink()
    assert rant_cmd.main(["report", str(copy), "--no-plots"]) == 0
    text = (copy / "report.md").read_text()
    committed = (folder / "report.md").read_text()
    table = [ln for ln in text.splitlines() if ln.startswith("| World coverage")]
    assert table and table[0] in committed  # the same numbers, from the same runs.csv


def test_records_store_relative_and_read_absolute(tmp_path: Path) -> None:
    from rant.experiments.records import read_csv, write_csv

    rec = {"experiment": "weather", "condition": "clear", "seed": 1, "status": "ok",
           "run_dir": str(tmp_path / "exp" / "runs" / "clear-s001")}
    out = {**rec, "run_dir": "/elsewhere/clear-s002"}
    write_csv([rec, out], tmp_path / "exp" / "runs.csv")
    raw = (tmp_path / "exp" / "runs.csv").read_text()
    assert "runs/clear-s001" in raw and str(tmp_path) not in raw
    moved = tmp_path / "moved"
    shutil.move(tmp_path / "exp", moved)
    rows = read_csv(moved / "runs.csv")
    assert rows[0]["run_dir"] == str(moved / "runs" / "clear-s001")
    assert rows[1]["run_dir"] == "/elsewhere/clear-s002"  # outside the folder: kept as given


class _Tty(io.StringIO):
    def isatty(self) -> bool:
        return True


def test_mission_progress_in_a_pipe_is_whole_lines() -> None:
    from rant.launch.launcher import Progress

    pipe = io.StringIO()
    prog = Progress(pipe, quiet=False)
    for tick in range(100, 1001, 100):  # the first report comes after start-up
        prog.show(tick, 1000, 5, 1, 0.032)
    prog.end()
    text = pipe.getvalue()
    assert "\r" not in text and text.endswith("\n")
    lines = text.splitlines()
    assert lines[0].startswith("mission:") and "3/32 sim s" in lines[0]
    assert "32/32 sim s" in lines[-1] and "robots 5, hotspots 1" in lines[-1]
    quiet = io.StringIO()
    Progress(quiet, quiet=True).show(10, 100, 1, 0, 0.032)
    assert quiet.getvalue() == ""


def test_mission_progress_counts_rate_from_the_first_report() -> None:
    from rant.launch.launcher import Progress

    prog = Progress(io.StringIO(), quiet=False)
    prog.show(400, 1000, 5, 0, 0.032)  # start-up is over: 400 ticks already done
    assert prog.bar.format_dict["initial"] == pytest.approx(400 * 0.032)
    assert prog.bar.n == pytest.approx(400 * 0.032)
    prog.end()


def test_runner_progress_on_a_terminal_keeps_the_lines() -> None:
    from rant.experiments import RunSpec
    from rant.experiments.runner import Progress

    tty = _Tty()
    prog = Progress(2, tty, clock=iter([0.0, 10.0, 20.0]).__next__)
    spec = RunSpec("weather", "clear", "clear", 1, "clear-s001", ())
    line = prog.update(spec, {"status": "ok", "wall_s": 9.0, "error": ""})
    prog.close()
    assert line.startswith("[1/2] weather clear-s001: ok") and line in tty.getvalue()
    assert prog.bar is not None
