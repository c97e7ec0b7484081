"""Configuration: TOML file, defaults, CLI overrides, and errors naming file and key."""

from pathlib import Path

import pytest

from pioneer_bridge.config import (
    ConfigError,
    DaemonConfig,
    StartPose,
    apply_overrides,
    load_config,
    user_socket_path,
)
from pioneer_bridge.url import SerialUrl, TcpUrl

FULL = """
[robot]
model = "p2de"
start_x_mm = 100
start_y_mm = -50.5
start_th_deg = 90

[link]
connect = "tcp://127.0.0.1:8101"
link_lost_s = 3
max_reconnects = 4

[controller]
config = "default"

[path]
world = "worlds/w.toml"

[log]
dir = "logs"

[control]
socket = "ctl.sock"

[limits]
max_vel_mm_s = 300

[safety]
sip_stale_s = 0.25
stop_on_stall = false
"""


def _write(tmp_path: Path, text: str) -> Path:
    path = tmp_path / "config.toml"
    path.write_text(text)
    return path


def test_full_file(tmp_path: Path) -> None:
    cfg = load_config(_write(tmp_path, FULL), explicit=True)
    assert cfg.model == "p2de"
    assert cfg.start == StartPose(100.0, -50.5, 90.0)
    assert cfg.link.url == TcpUrl("127.0.0.1", 8101)
    assert cfg.link.link_lost_s == 3.0
    assert cfg.link.max_reconnects == 4
    assert cfg.controller == "default"
    assert cfg.path.kind == "world" and cfg.path.world == tmp_path / "worlds" / "w.toml"
    assert cfg.log_dir == tmp_path / "logs"
    assert cfg.socket == tmp_path / "ctl.sock"
    assert cfg.limits.max_vel_mm_s == 300.0
    assert cfg.limits.max_rvel_deg_s == 100.0  # default kept
    assert cfg.safety.sip_stale_s == 0.25
    assert cfg.safety.stop_on_stall is False


def test_missing_default_file_gives_defaults(tmp_path: Path) -> None:
    cfg = load_config(tmp_path / "absent.toml", explicit=False)
    assert cfg == DaemonConfig()
    assert isinstance(cfg.link.url, SerialUrl)


def test_missing_explicit_file_is_an_error(tmp_path: Path) -> None:
    with pytest.raises(ConfigError, match="absent.toml: configuration file not found"):
        load_config(tmp_path / "absent.toml", explicit=True)


def test_flags_win(tmp_path: Path) -> None:
    cfg = load_config(_write(tmp_path, FULL), explicit=True)
    csv = tmp_path / "p.csv"
    cfg = apply_overrides(cfg, connect="/dev/pts/3", csv=csv, controller="paper",
                          log_dir=tmp_path, socket=tmp_path / "s")
    assert cfg.link.url == SerialUrl("/dev/pts/3")
    assert cfg.path.kind == "csv" and cfg.path.csv == csv
    assert cfg.controller == "paper"
    assert cfg.socket == tmp_path / "s"


def test_bad_connect_flag_is_named() -> None:
    with pytest.raises(ConfigError, match="--connect: .*scheme"):
        apply_overrides(DaemonConfig(), connect="udp://x")


def test_shape_path_table_is_kept_for_the_world_loader(tmp_path: Path) -> None:
    cfg = load_config(_write(tmp_path, '[path]\nkind = "circle"\nradius = 1000\n'),
                      explicit=True)
    assert cfg.path.kind == "shape"
    assert cfg.path.shape == {"kind": "circle", "radius": 1000}


@pytest.mark.parametrize(
    ("text", "expected"),
    [
        ("[robot]\nmodel = 3\n", r"\[robot\] model: expected a non-empty string"),
        ("[robot]\nmodel = \"p9zz\"\n", r"\[robot\] model: unknown robot model 'p9zz'"),
        ("[robot]\nstart_x_mm = \"far\"\n", r"\[robot\] start_x_mm: expected a number"),
        ("[link]\nconnect = \"udp://x\"\n", r"\[link\] connect: .*unknown scheme"),
        ("[link]\nspeed = 1\n", r"\[link\] speed: unknown key"),
        ("[link]\nlink_lost_s = -1\n", r"\[link\] link_lost_s: must be > 0"),
        ("[link]\nmax_reconnects = 1.5\n", r"\[link\] max_reconnects: expected an integer"),
        ("[nonsense]\na = 1\n", r"\[nonsense\]: unknown table"),
        ("robot = 1\n", r"robot: expected a table"),
        ("[limits]\nmax_vel_mm_s = true\n", r"\[limits\] max_vel_mm_s: expected a number"),
        ("[safety]\nresend_s = 5\n", r"\[safety\] resend_s: must be < 2 s"),
        ("[safety]\nstop_on_stall = 1\n", r"\[safety\] stop_on_stall: expected true or false"),
        ("[path]\nworld = \"a\"\ncsv = \"b\"\n", r"\[path\] csv: give only one"),
        ("[path]\nfile = \"a\"\n", r"\[path\] file: unknown key"),
        ("[robot\nmodel = 1\n", r"TOML syntax error"),
        ("[detour]\nafter_s = 0\n", r"\[detour\] after_s: must be > 0"),
        ("[detour]\nback_mm = -5\n", r"\[detour\] back_mm: must be >= 0"),
        ("[detour]\nmax_detours = 1.5\n", r"\[detour\] max_detours: expected an integer"),
        ("[detour]\nenabled = \"yes\"\n", r"\[detour\] enabled: expected true or false"),
        ("[detour]\nwhen = 1\n", r"\[detour\] when: unknown key"),
    ],
)
def test_errors_name_file_and_key(tmp_path: Path, text: str, expected: str) -> None:
    path = _write(tmp_path, text)
    with pytest.raises(ConfigError, match=expected) as info:
        load_config(path, explicit=True)
    assert str(info.value).startswith(str(path))


def test_the_shipped_example_configuration_loads() -> None:
    example = Path(__file__).resolve().parents[2] / "systemd" / "config.toml"
    cfg = load_config(example, explicit=True)
    assert cfg.link.url == SerialUrl("/dev/pioneer")
    assert cfg.controller == "default"
    assert cfg.safety.sip_stale_s == 0.3


def test_log_rotation_is_off_by_default_and_read_from_the_log_table(tmp_path: Path) -> None:
    assert load_config(_write(tmp_path, ""), explicit=True).log_rotate_mb is None
    cfg = load_config(_write(tmp_path, "[log]\nrotate_mb = 50\nrotate_hours = 0.5\n"),
                      explicit=True)
    assert (cfg.log_rotate_mb, cfg.log_rotate_hours) == (50.0, 0.5)
    with pytest.raises(ConfigError, match=r"\[log\] rotate_mb"):
        load_config(_write(tmp_path, "[log]\nrotate_mb = -1\n"), explicit=True)


def test_user_socket_path_is_in_the_runtime_folder() -> None:
    assert user_socket_path({"XDG_RUNTIME_DIR": "/run/user/1000"}, uid=1000) == Path(
        "/run/user/1000/pioneer-bridge.sock")
    # Without a (usable) runtime folder: a folder of the user's own in the temporary folder.
    for env in ({}, {"XDG_RUNTIME_DIR": "relative/dir"}):
        assert user_socket_path({**env, "TMPDIR": "/var/tmp"}, uid=1000) == Path(
            "/var/tmp/pioneer-bridge-1000/pioneer-bridge.sock")
    assert user_socket_path({}, uid=7).parent.name == "pioneer-bridge-7"


def test_the_detour_table_is_read(tmp_path: Path) -> None:
    cfg = load_config(_write(tmp_path, "[detour]\nafter_s = 8\nmax_detours = 1\n"
                                       "back_mm = 0\n"), explicit=True)
    assert (cfg.detour.after_s, cfg.detour.max_detours, cfg.detour.back_mm) == (8.0, 1, 0.0)
    assert cfg.detour.enabled
    off = load_config(_write(tmp_path, "[detour]\nenabled = false\n"), explicit=True)
    assert not off.detour.enabled
