"""Every `mrr` line of the README's Commands table, as written, exits 0 within a bound.

The names in the lines are resolved through AMENT_PREFIX_PATH (as the README says), which
here points at a copy of the installed share/mrr_ftc/ whose `paper_sec5` lasts 3 s, so the
runs are short. The module and bridge lines run in the background (the module line once per
module of the scenario, as its row says) and are stopped at the end; the other lines run
two at a time once that bridge has finished its 3 s (it stays up, so every graph command
has the nodes to look at). The working directory is a temporary folder with `config/params/`,
where the `--out` paths of the lines go.
"""
import os
import re
import shlex
import shutil
import subprocess
import sys
import time
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path

import pytest
import yaml
from ament_index_python.packages import get_package_share_directory

from mrr_sim_bridge.tools.up import stop_processes
from test.rosutil import domain_for

ROOT = Path(__file__).resolve().parents[2]
CLI = [sys.executable, "-m", "mrr_sim_bridge.tools.cli"]
BACKGROUND = ("mrr module", "mrr bridge")
BOUND_S = 90.0


def table_commands(readme: str) -> list[str]:
    """The backticked `mrr ...` commands of the venv column of the Commands table."""
    section = readme[readme.index("## Commands"):]
    rows = section[section.index("| what |"):].split("\n\n")[0].splitlines()[2:]
    out = []
    for row in rows:
        venv = row.split("|")[2]
        out += [c for c in re.findall(r"`([^`]+)`", venv) if c.startswith("mrr ")]
    return out


def _short_prefix(tmp: Path) -> Path:
    """A prefix with share/mrr_ftc/ copied from the installed one, paper_sec5 3 s long."""
    prefix = tmp / "prefix"
    share = prefix / "share" / "mrr_ftc"
    shutil.copytree(get_package_share_directory("mrr_ftc"), share)
    index = prefix / "share" / "ament_index" / "resource_index" / "packages"
    index.mkdir(parents=True)
    (index / "mrr_ftc").touch()
    scen = share / "config" / "scenarios" / "paper_sec5.yaml"
    raw = yaml.safe_load(scen.read_text())
    raw["duration"] = 3.0
    scen.write_text(yaml.safe_dump(raw, sort_keys=False))
    return prefix


def test_table_lists_the_commands_this_test_runs():
    commands = table_commands((ROOT / "README.md").read_text())
    assert any(c.startswith("mrr up ") for c in commands)
    assert {c.split()[1] for c in commands} >= {"up", "module", "bridge", "topic", "node",
                                                 "param", "fault", "payload", "scenario",
                                                 "calibrate", "params"}


def test_readme_commands_run_as_written(tmp_path):
    if not os.environ.get("AMENT_PREFIX_PATH"):
        pytest.skip("AMENT_PREFIX_PATH not set: run through `make test`")
    commands = table_commands((ROOT / "README.md").read_text())
    env = dict(os.environ, ROS_DOMAIN_ID=str(domain_for(90)), PYTHONUNBUFFERED="1",
               ROS_AUTOMATIC_DISCOVERY_RANGE="LOCALHOST",
               AMENT_PREFIX_PATH=str(_short_prefix(tmp_path)))
    cwd = tmp_path / "cwd"
    (cwd / "config" / "params").mkdir(parents=True)
    modules = ("m1", "m2", "m3")
    background: list[subprocess.Popen] = []
    results = {}

    def run(command: str) -> None:
        t0 = time.monotonic()
        proc = subprocess.run([*CLI, *shlex.split(command)[1:]], cwd=cwd, env=env,
                              capture_output=True, text=True, timeout=BOUND_S)
        results[command] = (proc.returncode, time.monotonic() - t0,
                            proc.stdout[-2000:] + proc.stderr[-2000:])

    try:
        for command in commands:
            if command.startswith("mrr up "):
                run(command)                       # first: it runs its own bridge
        for command in commands:
            if not command.startswith(BACKGROUND):
                continue
            lines = [re.sub(r"\bm1\b", m, command) for m in modules] \
                if command.startswith("mrr module") else [command]
            for line in lines:
                name = "bridge" if "bridge" in line else shlex.split(line)[2]
                with (tmp_path / f"{name}.log").open("w") as log:
                    background.append(subprocess.Popen(
                        [*CLI, *shlex.split(line)[1:]], cwd=cwd, env=env,
                        stdin=subprocess.DEVNULL, stdout=log, stderr=subprocess.STDOUT))
        deadline = time.monotonic() + BOUND_S
        while "done:" not in (tmp_path / "bridge.log").read_text():
            assert time.monotonic() < deadline, (tmp_path / "bridge.log").read_text()
            assert all(p.poll() is None for p in background), "a background line ended"
            time.sleep(0.2)      # polling a log file another process writes: no event
        # two at a time: each line is a separate process against the same running graph
        # (its own output file where it writes one), and the suite's time is bounded
        with ThreadPoolExecutor(max_workers=2) as pool:
            list(pool.map(run, [c for c in commands
                                if not c.startswith((*BACKGROUND, "mrr up "))]))
        assert all(p.poll() is None for p in background), "a background line ended"
    finally:
        stop_processes(background, timeout=10.0)
    failed = {c: r for c, r in results.items() if r[0] != 0}
    if failed:          # everything a reader needs to tell which process went wrong
        for command, (code, took, output) in failed.items():
            print(f"FAILED `{command}`: exit {code} after {took:.1f} s\n{output}")
        for log in [*sorted(tmp_path.glob("*.log")), *sorted(cwd.rglob("logs/*.log"))]:
            print(f"--- {log.name} (last 3000 characters)\n{log.read_text()[-3000:]}")
    assert not failed, sorted(failed)
    assert set(results) == {c for c in commands if not c.startswith(BACKGROUND)}
    assert (cwd / "results" / "sec5" / "metrics.json").exists()
    assert (cwd / "my.thresholds.yaml").exists()
    assert (cwd / "config" / "params" / "paper_sec5.yaml").exists()
