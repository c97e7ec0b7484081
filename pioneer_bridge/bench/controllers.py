"""The controllers the benchmark compares, by the names `run --controller` takes:

- ``default``: the dual fuzzy `Navigator` with the project's ``default`` configuration;
- ``paper``: the same Navigator with the paper-faithful ``paper`` configuration;
- ``pure-pursuit``: the baseline of :mod:`.purepursuit` (stops for obstacles, never passes them);
- a path to a controller TOML file (as `run --controller FILE` takes, e.g. one written by
  `pioneer-bridge tune`): the fuzzy Navigator with that configuration.

Every one of them is a navigator of the daemon's control cycle (`step(NavInput) -> NavOutput`),
so the benchmark runs exactly the cycle the daemon runs; the reference trajectory is built from
the world's ``[path]`` by the controller code with the named configuration.
"""

from __future__ import annotations

import math
from functools import lru_cache
from pathlib import Path

from pioneer_bridge.bench.purepursuit import PurePursuit, SonarMountXY
from pioneer_bridge.control.config import ControllerConfig
from pioneer_bridge.control.trajectory import Trajectory
from pioneer_bridge.cycle.loop import Navigating, Replanner
from sim.world import World

#: Controller name -> the controller configuration it runs (and builds its reference with).
CONFIG_OF: dict[str, str] = {"default": "default", "paper": "paper", "pure-pursuit": "default"}
CONTROLLER_NAMES = tuple(CONFIG_OF)
#: Names of earlier releases, with the name to use now.
RENAMED = {"fuzzy": "default", "fuzzy-paper": "paper"}


@lru_cache(maxsize=8)
def controller_config(name: str) -> ControllerConfig:
    """The configuration object of "default" / "paper" (cached per process)."""
    from pioneer_bridge.control.config import load_controller_config

    return load_controller_config(name)


def build_reference(world: World, config_name: str) -> Trajectory:
    """The sampled reference of ``world.path`` as the controller builds it for ``config_name``."""
    from pioneer_bridge.control import trajectory_from_path_spec

    if world.path is None:
        raise ValueError(f"{world.source}: the world has no [path] table; nothing to follow")
    return trajectory_from_path_spec(world.path, world, controller_config(config_name))


def front_sonar_mounts(model: str) -> list[SonarMountXY]:
    """The front ring's poses (ARIA order 0..7) of a robot model, for the baseline's stop."""
    from protocol.robots import robot_params

    return [
        SonarMountXY(p.x_mm, p.y_mm, math.radians(p.th_deg))
        for p in robot_params(model).front_sonar_poses
    ]


def config_name_of(name: str) -> str:
    """The configuration controller ``name`` runs and builds its reference with."""
    return CONFIG_OF.get(name, name)


def output_label(name: str) -> str:
    """How controller ``name`` is named in output files: a controller file by its stem
    (``tuned`` for ``runs/tuned.toml``), so that no path goes into a file name."""
    return Path(name).stem if name.endswith(".toml") else name


def make_navigator(name: str, trajectory: Trajectory, model: str = "p2de") -> Navigating:
    """A fresh navigator of controller ``name`` on ``trajectory`` (ValueError naming the known)."""
    check_name(name)
    if name == "pure-pursuit":
        return PurePursuit(front_sonar_mounts(model), trajectory)
    import dataclasses

    from pioneer_bridge.control.navigator import Navigator

    config = controller_config(config_name_of(name))
    if config.robot_model != model:
        config = dataclasses.replace(config, robot_model=model)
    return Navigator(config, trajectory)


def check_name(name: str) -> str:
    """``name`` if it is a benchmark controller, else ValueError naming the valid ones."""
    if name in CONFIG_OF or (name.endswith(".toml") and Path(name).is_file()):
        return name
    hint = f" (renamed: use {RENAMED[name]!r})" if name in RENAMED else ""
    raise ValueError(f"unknown controller {name!r}{hint}; known: {', '.join(CONTROLLER_NAMES)} "
                     "or a controller .toml file")


def parse_controllers(text: str) -> list[str]:
    """``"default,pure-pursuit"`` -> names, checked (ValueError naming the bad one)."""
    names = [n.strip() for n in text.split(",") if n.strip()]
    if not names:
        raise ValueError("--controllers: no controller given")
    try:
        return [check_name(n) for n in names]
    except ValueError as exc:
        raise ValueError(f"--controllers: {exc}") from None


def make_replanner(name: str, world: World) -> Replanner | None:
    """The cycle's detour planner for controller ``name`` in ``world`` (as the daemon builds
    it, `pioneer_bridge.plan.RunPlan.make_loop`); None for the pure-pursuit baseline, which
    is kept as simple as it was measured."""
    if check_name(name) == "pure-pursuit":
        return None
    from pioneer_bridge.control.detour import detour_planner

    model = world.robot.model
    return detour_planner(world.known_shapes(), controller_config(config_name_of(name)), model,
                          lambda trajectory: make_navigator(name, trajectory, model))
