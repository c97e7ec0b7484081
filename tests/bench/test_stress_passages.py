"""benchmarks/stress_passages.py: it finds every passage of a stress world with its room."""

import importlib.util
import sys
from pathlib import Path
from types import ModuleType

from pioneer_bridge.bench.stress import StressParams, generate_stress_world

ROOT = Path(__file__).resolve().parents[2]


def _load() -> ModuleType:
    spec = importlib.util.spec_from_file_location(
        "stress_passages", ROOT / "benchmarks" / "stress_passages.py")
    assert spec is not None and spec.loader is not None
    module = importlib.util.module_from_spec(spec)
    sys.modules.setdefault("stress_passages", module)
    spec.loader.exec_module(module)
    return module


def test_every_passage_is_found_with_the_room_the_generator_drew(tmp_path: Path) -> None:
    script, p = _load(), StressParams()
    found = 0
    for index in range(8):
        world = generate_stress_world(1, index)
        path = tmp_path / f"{world.name}.toml"
        path.write_text(world.text)
        ref, passages = script.passages(path)
        pairs = world.text.count('name = "passage-left-')
        assert len(passages) == pairs, world.name
        for room, at in passages:
            assert p.spare_mm[0] - 0.6 <= room <= p.spare_mm[1] + 0.6, (world.name, room)
            assert 0 < at < len(ref) - 1  # beside the reference, not past its ends
        found += pairs
    assert found >= 3  # the first eight worlds have passages to check
