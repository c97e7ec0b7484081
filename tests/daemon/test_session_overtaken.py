"""A daemon that fell behind acts on the newest SIP: the SIPs waiting before it run no cycle and
are counted, but their odometry and sonar readings are taken in (a pty, real bytes)."""

import asyncio
import os

import pytest

from pioneer_bridge.config import Limits, Safety, StartPose
from pioneer_bridge.cycle.loop import ControlLoop, CycleOutput
from pioneer_bridge.envelope import Envelope, EnvelopeConfig
from pioneer_bridge.latency import LatencyStats
from pioneer_bridge.link import Link
from pioneer_bridge.session import Session, SessionEnd
from pioneer_bridge.transport import open_serial
from pioneer_bridge.url import SerialUrl
from protocol import StreamDecoder, robot_params
from protocol.handshake import RobotIdentity
from protocol.packets import Sip, SonarReading, encode_packet


def _sips(xs_raw: list[int], sonars: list[int] | None = None) -> bytes:
    """SIPs at raw x positions, each carrying one reading of sonar ``sonars[k]`` (default 0)."""
    sonars = sonars or [0] * len(xs_raw)
    return b"".join(encode_packet(Sip(x_raw=x, battery_dv=130,
                                      sonar=(SonarReading(index, 100 + x),)))
                    for x, index in zip(xs_raw, sonars, strict=True))


EVENTS: list[tuple[str, str]] = []  # the last session's events (level, message)


def _run_session(batches: list[bytes]) -> tuple[Session, ControlLoop, list[CycleOutput]]:
    """Write each batch to the robot's side of a pty at once, a little apart, then close it."""
    params = robot_params("p2de")
    loop = ControlLoop(params, start=StartPose(), limits=Limits(), safety_cfg=Safety(),
                       navigator=None, envelope=Envelope(params, EnvelopeConfig(beam_deg=0.0)))
    outputs: list[CycleOutput] = []
    EVENTS.clear()

    async def scenario() -> tuple[Session, SessionEnd]:
        master, slave = os.openpty()
        device = os.ttyname(slave)
        transport = await open_serial(device, 9600)
        os.close(slave)
        link = Link(transport=transport, decoder=StreamDecoder(),
                    identity=RobotIdentity("sim", "Pioneer", "p2de"), config=None,
                    url=SerialUrl(device, 9600), baud=9600)
        session = Session(link, loop, link_lost_s=10.0, latency=LatencyStats(),
                          on_cycle=lambda out, *_: outputs.append(out),
                          on_event=lambda level, message: EVENTS.append((level, message)))
        running = asyncio.create_task(session.run())
        for batch in batches:
            os.write(master, batch)
            await asyncio.sleep(0.2)
        os.close(master)
        end = await asyncio.wait_for(running, 5)
        await link.close(polite=False)
        return session, end

    session, end = asyncio.run(scenario())
    assert end.kind == "lost"
    return session, loop, outputs


def test_sips_waiting_behind_a_newer_one_are_dropped() -> None:
    session, loop, outputs = _run_session([_sips([10, 20, 30])])
    assert session.sips == 1
    assert session.overtaken_sips == 2
    assert loop.cycles == 1 and len(outputs) == 1  # one cycle, on the newest SIP
    # Its pose is the newest SIP's odometry, from the same start as one cycle per SIP gives.
    one_by_one = _run_session([_sips([10]), _sips([20]), _sips([30])])[2]
    assert outputs[0].pose == one_by_one[-1].pose
    assert outputs[0].pose.x_mm > 0.0  # 20 raw units past the first SIP


def test_sips_that_come_one_by_one_each_get_a_cycle() -> None:
    session, loop, outputs = _run_session([_sips([10]), _sips([20]), _sips([30])])
    assert session.sips == 3
    assert session.overtaken_sips == 0
    assert len(outputs) == 3


def test_the_readings_of_the_sips_it_drops_are_taken_in() -> None:
    # Three SIPs at once, each with one echo of a different sonar (0, 3 and 7).
    session, loop, outputs = _run_session([_sips([10, 20, 30], sonars=[0, 3, 7])])
    assert session.overtaken_sips == 2 and len(outputs) == 1
    sonar = loop.front_sonar_mm
    assert [i for i, r in enumerate(sonar) if r is not None] == [0, 3, 7]
    assert loop.envelope is not None and len(loop.envelope.memory) == 3  # one point each
    record = loop.record(outputs[0])
    assert [i for i, r in enumerate(record.sonar_mm) if r is not None] == [0, 3, 7]


def test_sips_overtaken_after_the_first_cycle_count_as_the_hosts_stall() -> None:
    # One SIP, then eight at once (the host kept the daemon from seven): the cycle on the
    # newest records the seven, the robot clock counts them as received, and the envelope's
    # hold grows by the seven periods they stood for. A burst before the first cycle is the
    # SIPs owed from before the session, not a stall.
    session, loop, outputs = _run_session([_sips([10]), _sips(list(range(20, 100, 10)))])
    assert [out.overtaken_sips for out in outputs] == [0, 7]
    assert loop.record(outputs[-1]).overtaken_sips == 7
    assert loop.clock.host_stall_s == pytest.approx(0.7)
    assert ("warning", "the daemon fell behind: 7 SIPs (0.7 s of robot time) went by without"
            " a cycle; each command is checked 0.7 s longer until 30 s pass without such a"
            " stall") in EVENTS
    _, first_burst, _ = _run_session([_sips(list(range(10, 90, 10)))])
    assert first_burst.clock.host_stall_s == 0.0
    assert not any("fell behind" in message for _level, message in EVENTS)
