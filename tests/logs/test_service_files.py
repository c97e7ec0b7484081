"""Static checks of the unit file, the udev rule and the Foxglove layout (systemd is not run)."""

from __future__ import annotations

import json
import re
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

from pioneer_bridge.logs.channels import TOPICS

ROOT = Path(__file__).resolve().parents[2]
UNIT = ROOT / "systemd" / "pioneer-bridge.service"
RULES = ROOT / "systemd" / "99-pioneer.rules"
LAYOUT = ROOT / "pioneer_bridge" / "logs" / "foxglove_layout.json"
README = ROOT / "README.md"
SERVICE_DOC = ROOT / "docs" / "logs-and-service.md"


def _unit(path: Path) -> dict[str, dict[str, list[str]]]:
    """Sections -> key -> every value (systemd allows a key more than once)."""
    sections: dict[str, dict[str, list[str]]] = {}
    current: dict[str, list[str]] | None = None
    for number, raw in enumerate(path.read_text().splitlines(), 1):
        line = raw.strip()
        if not line or line.startswith(("#", ";")):
            continue
        if line.startswith("[") and line.endswith("]"):
            current = sections.setdefault(line[1:-1], {})
            continue
        assert current is not None, f"{path.name}:{number}: key outside a section"
        assert "=" in line, f"{path.name}:{number}: not KEY=VALUE: {line!r}"
        key, value = line.split("=", 1)
        assert re.fullmatch(r"[A-Za-z][A-Za-z0-9]*", key), f"{path.name}:{number}: bad key {key!r}"
        current.setdefault(key, []).append(value)
    return sections


def test_unit_has_the_required_service_settings() -> None:
    unit = _unit(UNIT)
    service = unit["Service"]
    one = {key: values[-1] for key, values in service.items()}
    assert one["Type"] == "notify"
    assert one["NotifyAccess"] == "main"
    assert one["KillSignal"] == "SIGINT"
    assert one["Restart"] == "on-failure"
    assert int(one["WatchdogSec"]) > 0 and int(one["TimeoutStopSec"]) > 2
    assert (one["User"], one["Group"]) == ("pioneer", "pioneer")
    assert "dialout" in one["SupplementaryGroups"].split()
    assert "pioneer-bridge" in one["StateDirectory"].split()
    assert one["ConfigurationDirectory"] == "pioneer-bridge"
    assert -20 <= int(one["Nice"]) < 0  # the control cycle ahead of the laptop's other work
    assert unit["Install"]["WantedBy"] == ["multi-user.target"]


def test_unit_runs_the_daemon_with_config_and_log_dir() -> None:
    exec_start = _unit(UNIT)["Service"]["ExecStart"][-1].split()
    program = Path(exec_start[0])
    # The script of the service's own virtual environment (see the install steps below).
    assert program.is_absolute() and program.parent.name == "bin"
    assert (program.name, exec_start[1]) == ("pioneer-bridge", "run")
    args = dict(zip(exec_start[2::2], exec_start[3::2], strict=True))
    assert args["--config"] == "/etc/pioneer-bridge/config.toml"
    assert args["--log-dir"].startswith("/var/lib/pioneer-bridge/")  # the StateDirectory
    assert args["--socket"].startswith("/run/pioneer-bridge/")  # the RuntimeDirectory


def test_hardening_keeps_serial_ports_visible() -> None:
    service = _unit(UNIT)["Service"]
    assert "PrivateDevices" not in service  # it would hide /dev/ttyUSB*
    for key, value in {
        "NoNewPrivileges": "yes",
        "ProtectSystem": "strict",
        "ProtectHome": "yes",
        "PrivateTmp": "yes",
        "ProtectKernelTunables": "yes",
    }.items():
        assert service[key] == [value], key
    if "DevicePolicy" in service:
        allowed = {v.split()[0] for v in service["DeviceAllow"]}
        assert {"char-ttyUSB", "char-ttyACM"} <= allowed


def test_udev_rule_makes_a_stable_symlink_for_the_adapter() -> None:
    rules = [
        line for line in RULES.read_text().splitlines() if line.strip() and not line.startswith("#")
    ]
    assert len(rules) == 1
    keys = dict(re.findall(r'([A-Z_]+(?:\{[A-Za-z_]+\})?)[+!=]?=+"([^"]*)"', rules[0]))
    assert keys["SUBSYSTEM"] == "tty"
    assert "ATTRS{serial}" in keys
    assert keys["SYMLINK"] == "pioneer"
    assert keys["GROUP"] == "dialout" and keys["MODE"] == "0660"
    assert keys["ENV{ID_MM_DEVICE_IGNORE}"] == "1"
    assert "udevadm info" in RULES.read_text()


def test_foxglove_layout_names_only_topics_the_log_writes() -> None:
    layout = json.loads(LAYOUT.read_text())
    topics = set(TOPICS)
    named = set(re.findall(r'"(/[a-z/_]+)(?:\.[a-z_]+)?"', json.dumps(layout)))
    assert named and named <= topics, named - topics
    from pioneer_bridge.logs.record import CYCLE_FIELDS

    fields = set(re.findall(r'"/pioneer/cycle\.([a-z_]+)"', json.dumps(layout)))
    assert {"battery_v", "eta_min_mm"} <= fields and fields <= set(CYCLE_FIELDS), fields
    panels = set(layout["configById"])

    def leaves(node: object) -> set[str]:
        if isinstance(node, str):
            return {node}
        assert isinstance(node, dict)
        return leaves(node["first"]) | leaves(node["second"])

    assert leaves(layout["layout"]) == panels


def test_systemd_accepts_the_unit(tmp_path: Path) -> None:
    tool = shutil.which("systemd-analyze")
    if tool is None:
        pytest.skip("systemd-analyze is not installed")
    # systemd checks that ExecStart's program is there; on this machine the service's venv is
    # not installed, so the copy runs the pioneer-bridge script beside this Python instead.
    program = _unit(UNIT)["Service"]["ExecStart"][-1].split()[0]
    here = Path(sys.executable).with_name("pioneer-bridge")
    if not here.is_file():
        pytest.skip("no pioneer-bridge script beside this Python")
    unit = tmp_path / UNIT.name
    unit.write_text(UNIT.read_text().replace(f"ExecStart={program} ", f"ExecStart={here} "))
    result = subprocess.run(
        [tool, "verify", str(unit)], capture_output=True, text=True, timeout=30, check=False
    )
    ours = [line for line in (result.stdout + result.stderr).splitlines() if UNIT.name in line]
    assert ours == [], ours


def _install_steps(doc: Path, heading: str) -> list[str]:
    """The shell lines of the first ``sh`` block under ``heading`` (continuations joined)."""
    text = doc.read_text()
    block = text[text.index(heading):].split("```sh\n", 1)[1].split("```", 1)[0]
    lines = [line.split(" #", 1)[0].strip() for line in block.replace("\\\n", " ").splitlines()]
    return [line for line in lines if line and not line.startswith("#")]


@pytest.mark.parametrize(
    ("doc", "heading"),
    [(README, "## Running as a service"), (SERVICE_DOC, "## Installing the service")],
)
def test_the_install_steps_make_what_the_unit_and_the_commands_use(doc: Path, heading: str) -> None:
    steps = _install_steps(doc, heading)
    words = [word for step in steps for part in step.split("&&") for word in [part.split()]]
    # pip into the system Python is refused on current Debian and Ubuntu (PEP 668): a venv,
    # whose script is the one the unit runs.
    assert not any(w[:4] == ["sudo", "python3", "-m", "pip"] for w in words), doc.name
    venvs = [w[-1] for w in words if w[1:4] == ["python3", "-m", "venv"]]
    assert len(venvs) == 1, (doc.name, venvs)
    program = _unit(UNIT)["Service"]["ExecStart"][-1].split()[0]
    assert program == f"{venvs[0]}/bin/pioneer-bridge"
    assert any(w[:4] == ["sudo", f"{venvs[0]}/bin/pip", "install", "."] for w in words)
    # Every file under /etc/pioneer-bridge that a step or the configuration uses is installed
    # by an earlier step, from a file of this repository that is what it claims to be.
    installed: dict[str, Path] = {}
    for w in words:
        if w[:2] == ["sudo", "install"] and "-D" in w:
            src, dst = ROOT / w[-2], w[-1]
            assert src.is_file(), (doc.name, src)
            installed[dst] = src
        for word in w:
            if word.startswith("/etc/pioneer-bridge/") and w[:2] != ["sudo", "install"]:
                assert word in installed, (doc.name, word, "used before it is installed")
    assert "/etc/pioneer-bridge/worlds/lab.toml" in installed
    from sim.world import load_world

    load_world(installed["/etc/pioneer-bridge/worlds/lab.toml"])  # a world file, not a stub
    config = installed["/etc/pioneer-bridge/config.toml"].read_text()
    for used in re.findall(r'"(/etc/pioneer-bridge/[^"]+)"', config):
        assert used in installed, ("config.toml", used)
