"""The daemon's configuration: a TOML file (``/etc/pioneer-bridge/config.toml`` by default), then
command-line flags on top.

Every problem raises `ConfigError` whose message names the file and the key (``[table] key``), so
`pioneer-bridge run` can print it and exit 2 before anything is started. Relative paths in the
file are resolved against the file's directory. See systemd/config.toml for a commented example.
"""

from __future__ import annotations

import math
import os
import tempfile
import tomllib
from collections.abc import Mapping
from dataclasses import dataclass, field, fields, replace
from pathlib import Path
from typing import Any

from pioneer_bridge.cycle.blocked import DetourRules
from pioneer_bridge.envelope.config import EnvelopeConfig, parse_envelope
from pioneer_bridge.errors import ConfigError
from pioneer_bridge.url import LinkUrl, SerialUrl, parse_link_url
from protocol.robots import OdometryCorrection

DEFAULT_CONFIG_PATH = Path("/etc/pioneer-bridge/config.toml")
#: The control socket the service unit passes (systemd/pioneer-bridge.service).
SERVICE_SOCKET_PATH = Path("/run/pioneer-bridge/control.sock")
SOCKET_NAME = "pioneer-bridge.sock"
DEFAULT_LOG_DIR = Path(".")




@dataclass(frozen=True, slots=True)
class StartPose:
    """Where the robot stands in the world frame when odometry reads zero."""

    x_mm: float = 0.0
    y_mm: float = 0.0
    th_deg: float = 0.0


@dataclass(frozen=True, slots=True)
class PathSource:
    """Where the reference path comes from: exactly one of a world file, a CSV, or a shape.

    ``shape`` is a `[path]` table in the world file format (e.g. ``kind = "circle"``), handed to
    the world loader (sim.world.parse_world) so there is one parser for paths.
    """

    world: Path | None = None
    csv: Path | None = None
    shape: Mapping[str, Any] | None = None

    @property
    def kind(self) -> str:
        """``"world"``, ``"csv"``, ``"shape"`` or ``"none"``."""
        if self.world is not None:
            return "world"
        if self.csv is not None:
            return "csv"
        if self.shape is not None:
            return "shape"
        return "none"


@dataclass(frozen=True, slots=True)
class Limits:
    """Motion limits sent to the robot at connect (SETV/SETRV/SETA/SETRA) and used to clamp."""

    max_vel_mm_s: float = 400.0
    max_rvel_deg_s: float = 100.0
    accel_mm_s2: float = 300.0
    decel_mm_s2: float = 300.0
    rot_accel_deg_s2: float = 100.0
    rot_decel_deg_s2: float = 100.0


@dataclass(frozen=True, slots=True)
class Safety:
    """When the loop stops the robot, and when the link is declared lost."""

    sip_stale_s: float = 0.3          # stop (VEL 0, RVEL 0) after this long without a SIP
    # Stop if a front sonar reading is older than this: six firings 320 ms apart (docs/p2os.md
    # §6.3) missed in a row mean a sonar that stopped. At 1 s, three readings lost with their
    # SIPs stopped the robot: on a link losing 45 % of its SIPs, 28 % of the cycles. Lost
    # readings are the envelope's business (speed from freshness, docs/envelope.md).
    sonar_max_age_s: float = 2.0
    stop_on_stall: bool = True
    resend_s: float = 0.5             # re-send VEL/RVEL at least this often while moving (§2.3)


@dataclass(frozen=True, slots=True)
class LinkSettings:
    """The robot link and its reconnect policy."""

    url: LinkUrl = SerialUrl("/dev/pioneer")
    link_lost_s: float = 2.0          # no SIP this long: link lost, reconnect (ARIA: 8 s, §7)
    connect_timeout_s: float = 5.0
    backoff_initial_s: float = 0.2
    backoff_max_s: float = 5.0
    max_reconnects: int | None = None  # None: forever


@dataclass(frozen=True, slots=True)
class DaemonConfig:
    """Everything `pioneer-bridge run` needs; built by `load_config` and `apply_overrides`."""

    source: Path | None = None
    model: str | None = None          # None: the subclass the robot reports at SYNC2
    start: StartPose | None = None    # None: the world file's [robot] pose, else the origin
    link: LinkSettings = field(default_factory=LinkSettings)
    controller: str = "default"        # "paper", "default" or a TOML file path
    path: PathSource = field(default_factory=PathSource)
    log_dir: Path = DEFAULT_LOG_DIR
    log_rotate_mb: float | None = None     # start a new log file past this size (None: never)
    log_rotate_hours: float | None = None  # start a new log file past this age (None: never)
    socket: Path | None = None        # None: no control socket (`run` puts in user_socket_path)
    limits: Limits = field(default_factory=Limits)
    safety: Safety = field(default_factory=Safety)
    odometry: OdometryCorrection = field(default_factory=OdometryCorrection)  # calibrate's
    envelope: EnvelopeConfig = field(default_factory=EnvelopeConfig)  # the safety envelope
    detour: DetourRules = field(default_factory=DetourRules)  # when blocked on the path


_TABLES: dict[str, set[str]] = {
    "robot": {"model", "start_x_mm", "start_y_mm", "start_th_deg"},
    "link": {"connect", "link_lost_s", "connect_timeout_s", "backoff_initial_s", "backoff_max_s",
             "max_reconnects"},
    "controller": {"config"},
    "path": set(),  # checked separately: world | csv | a shape table
    "log": {"dir", "rotate_mb", "rotate_hours"},
    "control": {"socket"},
    "limits": {f.name for f in Limits.__dataclass_fields__.values()},
    "safety": {f.name for f in Safety.__dataclass_fields__.values()},
    "odometry": {"ticks_mm_scale", "rev_count_scale", "drift_deg_per_m"},
    "envelope": {f.name for f in fields(EnvelopeConfig)},
    "detour": {f.name for f in fields(DetourRules)},
}


class _Reader:
    """Typed access to one table, with errors naming file, table and key."""

    def __init__(self, where: str, table: str, data: Mapping[str, Any]) -> None:
        self.where = where
        self.table = table
        self.data = data

    def fail(self, key: str, problem: str) -> ConfigError:
        return ConfigError(f"{self.where}: [{self.table}] {key}: {problem}")

    def number(self, key: str, default: float, *, positive: bool = True) -> float:
        if key not in self.data:
            return default
        value = self.data[key]
        if isinstance(value, bool) or not isinstance(value, int | float):
            raise self.fail(key, f"expected a number, got {value!r}")
        if not math.isfinite(value):
            raise self.fail(key, f"must be finite, got {value!r}")
        if positive and value <= 0:
            raise self.fail(key, f"must be > 0, got {value!r}")
        return float(value)

    def string(self, key: str) -> str | None:
        if key not in self.data:
            return None
        value = self.data[key]
        if not isinstance(value, str) or not value.strip():
            raise self.fail(key, f"expected a non-empty string, got {value!r}")
        return value

    def boolean(self, key: str, default: bool) -> bool:
        if key not in self.data:
            return default
        value = self.data[key]
        if not isinstance(value, bool):
            raise self.fail(key, f"expected true or false, got {value!r}")
        return value

    def path(self, key: str, base: Path) -> Path | None:
        text = self.string(key)
        if text is None:
            return None
        path = Path(text).expanduser()
        return path if path.is_absolute() else base / path


def user_socket_path(environ: Mapping[str, str] | None = None, uid: int | None = None) -> Path:
    """The control socket of a `run` or `ctl` given none: in this user's runtime folder.

    ``$XDG_RUNTIME_DIR/pioneer-bridge.sock`` (the per-user folder a login session provides),
    else ``pioneer-bridge-<uid>/pioneer-bridge.sock`` in ``$TMPDIR`` or the system's temporary
    folder: a folder of this user's own that `pioneer_bridge.ctlsocket.private_dir` creates
    with mode 0700 (not here: this only names it).
    """
    env = os.environ if environ is None else environ
    runtime = env.get("XDG_RUNTIME_DIR", "")
    if runtime and Path(runtime).is_absolute():
        return Path(runtime) / SOCKET_NAME
    user = os.getuid() if uid is None else uid
    tmp = env.get("TMPDIR", "") or tempfile.gettempdir()
    return Path(tmp) / f"pioneer-bridge-{user}" / SOCKET_NAME


def load_config(path: Path | None = None, *, explicit: bool = False) -> DaemonConfig:
    """Read a configuration file.

    ``path`` None means the default location. A missing file is an error only if ``explicit``
    (given with --config); the default file may be absent, and then the defaults apply.
    """
    file = path if path is not None else DEFAULT_CONFIG_PATH
    if not file.exists():
        if explicit:
            raise ConfigError(f"{file}: configuration file not found")
        return DaemonConfig()
    try:
        raw = file.read_bytes()
    except OSError as exc:
        raise ConfigError(f"{file}: cannot read configuration ({exc.strerror or exc})") from None
    try:
        data = tomllib.loads(raw.decode("utf-8"))
    except UnicodeDecodeError as exc:
        raise ConfigError(f"{file}: not UTF-8 text ({exc})") from None
    except tomllib.TOMLDecodeError as exc:
        raise ConfigError(f"{file}: TOML syntax error: {exc}") from None
    return parse_config(data, file)


def parse_config(data: Mapping[str, Any], file: Path) -> DaemonConfig:
    """Build a `DaemonConfig` from parsed TOML (``file`` names it in errors, anchors paths)."""
    where = str(file)
    base = file.parent
    for table, value in data.items():
        if table not in _TABLES:
            raise ConfigError(f"{where}: [{table}]: unknown table (known: "
                              f"{', '.join(sorted(_TABLES))})")
        if not isinstance(value, dict):
            raise ConfigError(f"{where}: {table}: expected a table [{table}], got {value!r}")
        allowed = _TABLES[table]
        if table != "path":
            for key in value:
                if key not in allowed:
                    raise ConfigError(f"{where}: [{table}] {key}: unknown key (known: "
                                      f"{', '.join(sorted(allowed))})")

    def reader(table: str) -> _Reader:
        return _Reader(where, table, data.get(table, {}))

    robot = reader("robot")
    model = robot.string("model")
    if model is not None:
        model = _check_model(robot, model)
    start: StartPose | None = None
    if any(k in robot.data for k in ("start_x_mm", "start_y_mm", "start_th_deg")):
        start = StartPose(
            x_mm=robot.number("start_x_mm", 0.0, positive=False),
            y_mm=robot.number("start_y_mm", 0.0, positive=False),
            th_deg=robot.number("start_th_deg", 0.0, positive=False),
        )

    link_r = reader("link")
    defaults = LinkSettings()
    url = defaults.url
    connect = link_r.string("connect")
    if connect is not None:
        try:
            url = parse_link_url(connect)
        except ValueError as exc:
            raise link_r.fail("connect", str(exc)) from None
    max_reconnects: int | None = None
    if "max_reconnects" in link_r.data:
        value = link_r.data["max_reconnects"]
        if isinstance(value, bool) or not isinstance(value, int) or value < 0:
            raise link_r.fail("max_reconnects", f"expected an integer >= 0 (0: forever), "
                                                f"got {value!r}")
        max_reconnects = value or None
    link = LinkSettings(
        url=url,
        link_lost_s=link_r.number("link_lost_s", defaults.link_lost_s),
        connect_timeout_s=link_r.number("connect_timeout_s", defaults.connect_timeout_s),
        backoff_initial_s=link_r.number("backoff_initial_s", defaults.backoff_initial_s),
        backoff_max_s=link_r.number("backoff_max_s", defaults.backoff_max_s),
        max_reconnects=max_reconnects,
    )
    if link.backoff_max_s < link.backoff_initial_s:
        raise link_r.fail("backoff_max_s", f"must be >= backoff_initial_s "
                                           f"({link.backoff_initial_s})")

    ctl_r = reader("controller")
    controller = ctl_r.string("config") or "default"
    if controller not in ("paper", "default"):
        controller_path = ctl_r.path("config", base)
        assert controller_path is not None
        controller = str(controller_path)

    path = _parse_path(reader("path"), base)

    log_r = reader("log")
    log_dir = log_r.path("dir", base) or DEFAULT_LOG_DIR
    log_rotate_mb = log_r.number("rotate_mb", 0.0) or None
    log_rotate_hours = log_r.number("rotate_hours", 0.0) or None
    socket = reader("control").path("socket", base)

    lim_r = reader("limits")
    ld = Limits()
    limits = Limits(**{name: lim_r.number(name, getattr(ld, name))
                       for name in Limits.__dataclass_fields__})
    saf_r = reader("safety")
    sd = Safety()
    safety = Safety(
        sip_stale_s=saf_r.number("sip_stale_s", sd.sip_stale_s),
        sonar_max_age_s=saf_r.number("sonar_max_age_s", sd.sonar_max_age_s),
        stop_on_stall=saf_r.boolean("stop_on_stall", sd.stop_on_stall),
        resend_s=saf_r.number("resend_s", sd.resend_s),
    )
    if safety.resend_s >= 2.0:
        # The firmware watchdog is 2 s by default (docs/p2os.md §2.3); re-send well inside it.
        raise saf_r.fail("resend_s", f"must be < 2 s (the robot's watchdog), got {safety.resend_s}")
    if link.link_lost_s <= safety.sip_stale_s:
        raise link_r.fail("link_lost_s", f"must be longer than [safety] sip_stale_s "
                                         f"({safety.sip_stale_s})")
    return DaemonConfig(source=file, model=model, start=start, link=link, controller=controller,
                        path=path, log_dir=log_dir, log_rotate_mb=log_rotate_mb,
                        log_rotate_hours=log_rotate_hours, socket=socket, limits=limits,
                        safety=safety, odometry=_parse_odometry(reader("odometry")),
                        envelope=_parse_envelope(data.get("envelope", {}), where),
                        detour=_parse_detour(reader("detour")))


def _parse_detour(reader: _Reader) -> DetourRules:
    """[detour]: when a robot blocked on its path backs off and plans around (docs/daemon.md);
    each key is checked by `DetourRules` itself, as [odometry] is by its class."""
    d = DetourRules()
    values: dict[str, Any] = {"enabled": reader.boolean("enabled", d.enabled)}
    for f in fields(DetourRules):
        key = f.name
        if key == "enabled" or key not in reader.data:
            continue
        if isinstance(getattr(d, key), int):
            values[key] = reader.data[key]  # DetourRules says what an integer key must be
        else:
            values[key] = reader.number(key, getattr(d, key), positive=False)
        try:
            DetourRules(**{key: values[key]})
        except ValueError as exc:
            raise reader.fail(key, str(exc).removeprefix(f"DetourRules.{key}: ")) from None
    return DetourRules(**values)


def _parse_envelope(table: Mapping[str, Any], where: str) -> EnvelopeConfig:
    """[envelope]: the safety envelope's settings (docs/envelope.md)."""
    try:
        return parse_envelope(table, where)
    except ValueError as exc:
        raise ConfigError(str(exc)) from None


def _parse_odometry(reader: _Reader) -> OdometryCorrection:
    """[odometry]: the corrections `pioneer-bridge calibrate` measured (protocol.robots)."""
    values: dict[str, float] = {}
    for key in sorted(_TABLES["odometry"]):
        values[key] = reader.number(key, getattr(OdometryCorrection(), key), positive=False)
        try:
            OdometryCorrection(**{key: values[key]})
        except ValueError as exc:
            raise reader.fail(key, str(exc).removeprefix(f"{key} ")) from None
    return OdometryCorrection(**values)


def _check_model(reader: _Reader, model: str) -> str:
    from protocol import ROBOT_MODELS

    key = model.lower()
    if key not in ROBOT_MODELS:
        raise reader.fail("model", f"unknown robot model {model!r} (known: "
                                   f"{', '.join(sorted(ROBOT_MODELS))})")
    return key


def _parse_path(reader: _Reader, base: Path) -> PathSource:
    data = reader.data
    chosen = [k for k in ("world", "csv", "kind") if k in data]
    if len(chosen) > 1:
        raise reader.fail(chosen[1], f"give only one of world, csv or a shape (kind = ...); "
                                     f"found {', '.join(chosen)}")
    if "world" in data or "csv" in data:
        key = "world" if "world" in data else "csv"
        extra = sorted(set(data) - {key})
        if extra:
            raise reader.fail(extra[0], f"unknown key beside {key}")
        file = reader.path(key, base)
        assert file is not None
        return PathSource(world=file) if key == "world" else PathSource(csv=file)
    if "kind" in data:
        return PathSource(shape=dict(data))
    if data:
        raise reader.fail(sorted(data)[0], "unknown key (expected world, csv, or a shape "
                                           "table with kind = ...)")
    return PathSource()


def apply_overrides(config: DaemonConfig, *, connect: str | None = None,
                    world: Path | None = None, csv: Path | None = None,
                    controller: str | None = None, log_dir: Path | None = None,
                    socket: Path | None = None) -> DaemonConfig:
    """Command-line flags on top of the file (flags win). ConfigError names the flag."""
    if connect is not None:
        try:
            url = parse_link_url(connect)
        except ValueError as exc:
            raise ConfigError(f"--connect: {exc}") from None
        config = replace(config, link=replace(config.link, url=url))
    if world is not None and csv is not None:
        raise ConfigError("--world and --path: give only one")
    if world is not None:
        config = replace(config, path=PathSource(world=world))
    if csv is not None:
        config = replace(config, path=PathSource(csv=csv))
    if controller is not None:
        config = replace(config, controller=controller)
    if log_dir is not None:
        config = replace(config, log_dir=log_dir)
    if socket is not None:
        config = replace(config, socket=socket)
    return config
