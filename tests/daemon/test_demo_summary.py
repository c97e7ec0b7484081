"""The demo's summary line for a daemon that fell behind its robot (pure, from cycle records)."""

from pioneer_bridge.demo import fell_behind


def test_sips_overtaken_after_the_first_cycle_are_told() -> None:
    cycles = [{"overtaken_sips": 4}, {"overtaken_sips": 0}, {"overtaken_sips": 1},
              {"overtaken_sips": None}, {"overtaken_sips": 3}]
    assert fell_behind(cycles) == ("4 SIPs overtaken in 2 cycles, at most 3 at once (the"
                                   " envelope then checked each command longer, docs/daemon.md)")


def test_one_cycle_is_one() -> None:
    text = fell_behind([{"overtaken_sips": 4}, {"overtaken_sips": 2}])
    assert text is not None and text.startswith("2 SIPs overtaken in 1 cycle, at most 2 at once")
    text = fell_behind([{"overtaken_sips": 4}, {"overtaken_sips": 1}])
    assert text is not None and text.startswith("1 SIP overtaken in 1 cycle, at most 1 at once")


def test_a_daemon_that_kept_up_has_no_such_line() -> None:
    # The first cycle's burst is the SIPs owed from before the session; an older log has no
    # overtaken_sips at all.
    assert fell_behind([{"overtaken_sips": 5}, {"overtaken_sips": 0}]) is None
    assert fell_behind([{"x_mm": 0.0}, {"x_mm": 1.0}]) is None
    assert fell_behind([]) is None
