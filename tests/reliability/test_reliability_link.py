"""Faults on the robot link, through real bytes: the emulator and the daemon as processes.

Each test starts ``pioneer-sim`` with a ``--fault`` and ``pioneer-bridge run
--until-done`` against it at ``--speed 10``, then checks what happened on the emulator's
recorded bytes (``--record``), its truth log and the daemon's MCAP log, never on how fast this
machine is. Time bounds that are the property itself (300 ms, 2 s) are checked on recorded
timestamps, with the slack stated in the test.
"""

from __future__ import annotations

import json
import math
import socket
import time
from pathlib import Path
from typing import Any

import pytest
from reliability_helpers import (
    SPEED,
    Event,
    circle_world,
    contacts,
    is_motion,
    is_reset,
    is_sip,
    read_topic,
    read_truth,
    record_events,
    sessions,
    start_daemon,
    start_sim,
    wait_for,
)

from protocol import SYNC0, Command, StreamDecoder
from sim.record import replay_tx

pytestmark = pytest.mark.hil

RUN_TIMEOUT_S = 60.0  # wall-clock guard only: a run that hangs fails instead of blocking CI


def _status(sock: Path) -> dict[str, Any] | None:
    """One `status` request on the daemon's control socket (None if it is not up)."""
    return _request(sock, b'{"cmd": "status"}')


def _request(sock: Path, line: bytes) -> dict[str, Any] | None:
    """One request on the daemon's control socket (None if it is not up)."""
    try:
        with socket.socket(socket.AF_UNIX, socket.SOCK_STREAM) as s:
            s.settimeout(2.0)
            s.connect(str(sock))
            s.sendall(line + b"\n")
            buf = b""
            while b"\n" not in buf:
                chunk = s.recv(65536)
                if not chunk:
                    return None
                buf += chunk
        reply: dict[str, Any] = json.loads(buf.split(b"\n", 1)[0])
        return reply
    except OSError:
        return None


@pytest.mark.parametrize("pty", [False, True], ids=["tcp", "pty"])
def test_noisy_link_circle_completes_without_contact(
    tmp_path: Path, cleanup: list[Any], pty: bool
) -> None:
    """1 % of robot bytes corrupted and 5 % of SIPs dropped: the daemon keeps controlling, never
    crashes, counts what it rejected, and the circle (with an unforeseen pillar beside it) is
    completed without contact according to the emulator's truth log."""
    world = circle_world(tmp_path)
    # At 5x, not 10x: the pillar leaves the body 8 mm on the path, and at 10x the daemon's
    # wall-clock latency becomes ten times as much robot time, which clipped it in 1 run of 4.
    sim = start_sim(tmp_path, world, fault="corrupt=0.01,drop-sip=0.05", pty=pty,
                    speed=5.0, extra=["--seed", "7"])
    cleanup.append(sim)
    sock = tmp_path / "ctl.sock"
    daemon = start_daemon(tmp_path, sim.url, world, extra=["--socket", str(sock)])
    cleanup.append(daemon)
    statuses: list[dict[str, Any]] = []
    deadline = time.monotonic() + RUN_TIMEOUT_S
    while daemon.proc.poll() is None and time.monotonic() < deadline:
        reply = _status(sock)
        if reply is not None and reply.get("ok"):
            statuses.append(reply)
        time.sleep(0.1)
    code = daemon.wait(5)
    sim.stop()
    assert code == 0, daemon.stderr.read_text()[-3000:]

    truth = read_truth(sim.truth)
    assert contacts(truth) == []
    events = record_events(sim.record)
    assert len(sessions(events)) == 1, "the noise alone must not cost the link"

    # What the corruption did to the stream, replayed from the record into a fresh decoder.
    replay = StreamDecoder()
    replay_tx(sim.record, replay)
    assert replay.stats.bad_checksums > 10
    # The daemon counted its rejects (status `decoder`), bounded by what was on the wire.
    counted = [s["decoder"] for s in statuses if s.get("decoder")]
    assert counted, "no status reply carried decoder counters"
    last = counted[-1]
    assert 0 < last["bad_checksums"] <= replay.stats.bad_checksums
    assert 0 < last["garbage_bytes"] <= replay.stats.garbage_bytes
    (tmp_path / "measured-noisy.json").write_text(json.dumps({
        "link": "pty" if pty else "tcp",
        "sips_sent": sum(1 for e in events if is_sip(e)),
        "bad_checksums_on_wire": replay.stats.bad_checksums,
        "garbage_bytes_on_wire": replay.stats.garbage_bytes,
        "daemon_last_status": last,
        "sim_time_s": truth[-1]["t_s"],
    }))


def _first_after(events: list[Event], t_s: float, pred: Any) -> Event | None:
    return next((e for e in events if e.t_s >= t_s and pred(e)), None)


@pytest.mark.parametrize("pty", [False, True], ids=["tcp", "pty"])
def test_link_loss_reconnects_resyncs_and_sends_nothing_on_stale_data(
    tmp_path: Path, cleanup: list[Any], pty: bool
) -> None:
    """The robot starts still open from a previous session (already-open), and the emulator
    drops the connection 6 s (simulated) into the run (TCP: closes it; pty: ends the session,
    the port stays open and silent). The daemon reconnects with backoff,
    resyncs each time, carries on from the robot's current pose and completes the path. No
    non-zero VEL/RVEL is sent in a session before that session's first fresh SIP."""
    world = circle_world(tmp_path, pillar=False)
    sim = start_sim(tmp_path, world, fault="already-open,disconnect-after=6", pty=pty)
    cleanup.append(sim)
    daemon = start_daemon(tmp_path, sim.url, world)
    cleanup.append(daemon)
    code = daemon.wait(RUN_TIMEOUT_S)
    sim.stop()
    assert code == 0, daemon.stderr.read_text()[-3000:]

    events = record_events(sim.record)
    per_session = sessions(events)
    # Connections with a handshake. On a pty the emulator's session end does not close the
    # port: the daemon notices the silence (stale-SIP stop, then link lost after link_lost_s),
    # and the record shows the bytes it wrote meanwhile as a connection without a handshake.
    handshakes = [s for s in per_session if any(e.kind == "cmd" and e.command == Command.OPEN
                                                for e in s)]
    assert len(handshakes) == 2, [len(s) for s in per_session]
    first, second = handshakes
    # Already open: the emulator streamed SIPs at once; the daemon closed it and resynced.
    assert any(e.kind == "cmd" and e.command == Command.CLOSE for e in first)
    # Each session: the handshake, then commands; no motion before the session's first SIP
    # that follows OPEN (stale SIPs of the previous session do not count).
    for session in handshakes:
        opened = next(e for e in session if e.kind == "cmd" and e.command == Command.OPEN)
        fresh = _first_after(session, opened.t_s, is_sip)
        assert fresh is not None
        early = [e for e in session if is_motion(e) and e.t_s <= fresh.t_s]
        assert early == [], early[:3]
    # Between the link loss and the first fresh SIP after the resync: no non-zero VEL/RVEL.
    lost_at = next(e for e in events if e.kind == "disconnect")
    opened = next(e for e in second if e.kind == "cmd" and e.command == Command.OPEN)
    fresh = _first_after(second, opened.t_s, is_sip)
    assert fresh is not None
    stale = [e for e in events if is_motion(e) and lost_at.t_s < e.t_s <= fresh.t_s]
    # Allowed: the cycle of the last SIP before the loss, if the daemon wrote it just after the
    # loss was recorded (one VEL/RVEL pair, well inside the 300 ms stale bound).
    last_before = [e for e in first if is_sip(e) and e.t_s <= lost_at.t_s][-1]
    stale = [e for e in stale if e.wall_s - last_before.wall_s > 0.2]
    assert stale == [], stale[:3]
    stops = [e for e in events if is_motion(e, nonzero=False) and lost_at.t_s < e.t_s
             <= fresh.t_s]
    if pty:  # the link stayed open: the daemon stopped the robot on the silence
        assert stops and stops[0].wall_s - lost_at.wall_s <= 0.3 + 0.2
    # The second session resynced on the first try: exactly one SYNC0 from the daemon in it.
    syncs = [e for e in second if e.kind == "cmd" and e.command == SYNC0]
    assert len(syncs) == 1
    # Backoff: the daemon said it was reconnecting, with a delay.
    delays = [e["delay_s"] for e in daemon.events() if e.get("event") == "reconnecting"]
    assert delays and all(d > 0 for d in delays)

    # Carried on from the current pose. The daemon anchors the new session's odometry at its
    # last estimate (no jump), so what it can get wrong is only what the robot did while it
    # could not see it: the true motion between the last SIP before the loss and the first SIP
    # after the resync (d mm and dth rad), whose heading part grows with the distance driven
    # afterwards. A reset to the start pose would be off by the whole distance driven.
    cycles = read_topic(next(daemon.log_dir.glob("*.mcap")), "/pioneer/cycle")
    truth = read_truth(sim.truth)

    def true_at(t_s: float) -> dict[str, Any]:
        return [s for s in truth if s["t_s"] <= t_s + 1e-6][-1]

    a, b = true_at(last_before.t_s), true_at(fresh.t_s)
    unseen_mm = math.hypot(b["x_mm"] - a["x_mm"], b["y_mm"] - a["y_mm"])
    unseen_rad = abs(math.radians((b["th_deg"] - a["th_deg"] + 180.0) % 360.0 - 180.0))
    last_sip = [e for e in second if is_sip(e)][-1]
    after = [s for s in truth if fresh.t_s <= s["t_s"] <= last_sip.t_s]
    driven_after_mm = sum(math.hypot(q["x_mm"] - p["x_mm"], q["y_mm"] - p["y_mm"])
                          for p, q in zip(after, after[1:], strict=False))
    # The daemon's last cycle ran on the last SIP of the run: compare with the true pose when
    # that SIP was built (the robot brakes on after it).
    final_truth = true_at(last_sip.t_s)
    final_cycle = cycles[-1][1]
    err_mm = math.hypot(final_cycle["x_mm"] - final_truth["x_mm"],
                        final_cycle["y_mm"] - final_truth["y_mm"])
    bound_mm = unseen_mm + driven_after_mm * unseen_rad + 20.0
    assert err_mm <= bound_mm, (err_mm, unseen_mm, unseen_rad, driven_after_mm)
    # No jump at the reconnect: the last cycle before the second `connected` event (the
    # daemon's own log) and the first after it are within 5 mm.
    log_file = next(daemon.log_dir.glob("*.mcap"))
    connects = [t for t, m in read_topic(log_file, "/pioneer/log")
                if str(m.get("message", "")).startswith("connected")]
    assert len(connects) == 2, connects
    k = next(i for i, (t, _c) in enumerate(cycles) if t >= connects[1])
    jump_mm = math.hypot(cycles[k][1]["x_mm"] - cycles[k - 1][1]["x_mm"],
                         cycles[k][1]["y_mm"] - cycles[k - 1][1]["y_mm"])
    assert jump_mm < 5.0, jump_mm
    reconnect_t = second[0].t_s
    driven_before = [s for s in truth if s["t_s"] <= reconnect_t][-1]
    assert (driven_before["x_mm"] ** 2 + driven_before["y_mm"] ** 2) ** 0.5 > 300.0
    assert contacts(truth) == []
    (tmp_path / "measured-linkloss.json").write_text(json.dumps({
        "link": "pty" if pty else "tcp",
        "stop_after_loss_wall_s": stops[0].wall_s - lost_at.wall_s if stops else None,
        "backoff_delays_s": delays, "loss_to_fresh_sip_wall_s": fresh.wall_s - lost_at.wall_s,
        "loss_to_fresh_sip_sim_s": fresh.t_s - lost_at.t_s, "final_pose_error_mm": err_mm,
        "unseen_motion_mm": unseen_mm, "unseen_turn_deg": math.degrees(unseen_rad),
        "error_bound_mm": bound_mm, "pose_jump_at_reconnect_mm": jump_mm,
        "close_sent_for_already_open": True}))


def test_silence_stops_the_robot_within_300_ms_and_says_why(
    tmp_path: Path, cleanup: list[Any]
) -> None:
    """SIPs stop 5 s (simulated) into the run but the link stays open: the daemon writes VEL 0
    and RVEL 0 within 300 ms of robot time of the last SIP and logs the reason; the link is
    then declared lost (after link_lost_s), the daemon reconnects and finishes the path.

    The daemon's stale-SIP limit is robot time, which it measures on the SIP stream, and at
    least 100 ms of its own clock (at the emulator's ten times real time, the floor decides).
    The bound is checked on the emulator's wall timestamps of the record: last SIP sent ->
    VEL 0 received, no sooner than that limit, and no later than that plus 200 ms of wall
    time of slack for process scheduling on a loaded 2-core machine."""
    world = circle_world(tmp_path, pillar=False)
    sim = start_sim(tmp_path, world, fault="stall-after=5")
    cleanup.append(sim)
    daemon = start_daemon(tmp_path, sim.url, world)
    cleanup.append(daemon)
    code = daemon.wait(RUN_TIMEOUT_S)
    sim.stop()
    assert code == 0, daemon.stderr.read_text()[-3000:]

    per_session = sessions(record_events(sim.record))
    assert len(per_session) == 2
    stalled = per_session[0]
    last_sip = [e for e in stalled if is_sip(e)][-1]
    after = [e for e in stalled if e.wall_s >= last_sip.wall_s and e.kind == "cmd"]
    vel0 = next(e for e in after if e.command == Command.VEL and e.arg == 0)
    rvel0 = next(e for e in after if e.command == Command.RVEL and e.arg == 0)
    # Commands before the stop answer SIPs the daemon received before the silence (at most one
    # VEL per SIP's cycle; at 10x a loaded daemon can be a few SIPs behind, so some of them come
    # after the last SIP was sent); from the stop on, nothing moves.
    vels_before_stop = sum(1 for e in stalled if e.kind == "cmd" and e.command == Command.VEL
                           and e.wall_s < vel0.wall_s)
    sips_sent = sum(1 for e in stalled if is_sip(e))
    assert vels_before_stop <= sips_sent
    assert not any(is_motion(e) for e in after if e.wall_s >= vel0.wall_s), \
        "motion commanded on stale data"
    gap_s = max(vel0.wall_s, rvel0.wall_s) - last_sip.wall_s
    stale_wall_s = max(0.3 / SPEED, 0.1)  # robot time, but never under 100 ms of the host's
    assert gap_s + 0.002 >= stale_wall_s and gap_s <= stale_wall_s + 0.2, gap_s
    assert daemon.has_event("no fresh SIP")
    (tmp_path / "measured-silence.json").write_text(json.dumps({"stop_after_wall_s": gap_s}))


def test_reset_packet_is_handled_and_the_run_completes(tmp_path: Path, cleanup: list[Any]) -> None:
    """A microcontroller reset (0xFF packet, then the sync state) 4 s into the run: the daemon
    treats it as a lost link, stops sending motion, resyncs and completes the path."""
    world = circle_world(tmp_path, pillar=False)
    sim = start_sim(tmp_path, world, fault="reset-after=4")
    cleanup.append(sim)
    daemon = start_daemon(tmp_path, sim.url, world)
    cleanup.append(daemon)
    code = daemon.wait(RUN_TIMEOUT_S)
    sim.stop()
    assert code == 0, daemon.stderr.read_text()[-3000:]
    events = record_events(sim.record)
    reset = next(e for e in events if is_reset(e))
    # After the reset, the next command frames are a new handshake (SYNC0 first) and no
    # motion is sent before a fresh SIP follows a new OPEN.
    after = [e for e in events if e.t_s >= reset.t_s]
    opened = next(e for e in after if e.kind == "cmd" and e.command == Command.OPEN)
    fresh = _first_after(after, opened.t_s, is_sip)
    assert fresh is not None
    stale = [e for e in after if is_motion(e) and e.t_s <= fresh.t_s]
    # Allowed: the one VEL/RVEL pair of the cycle of the SIP that came just before the reset
    # packet in the same read (written within 20 ms of wall time of the reset).
    sip_before = [e for e in events if is_sip(e) and e.t_s < reset.t_s][-1]
    if stale and reset.wall_s - sip_before.wall_s < 0.02:
        stale = [e for e in stale if e.wall_s - reset.wall_s > 0.02]
    assert stale == [], stale[:3]
    first_cmd = next(e for e in after if e.kind == "cmd" and e.command != Command.VEL
                     and e.command != Command.RVEL)
    assert first_cmd.command == SYNC0
    assert daemon.has_event("robot reset")
    assert contacts(read_truth(sim.truth)) == []
    (tmp_path / "measured-reset.json").write_text(json.dumps({
        "reset_to_fresh_sip_wall_s": fresh.wall_s - reset.wall_s,
        "reset_to_fresh_sip_sim_s": fresh.t_s - reset.t_s}))


def test_estop_stops_commands_while_the_flag_is_set(tmp_path: Path, cleanup: list[Any]) -> None:
    """The e-stop is pressed 4 s in and released 1 s later (simulated). While the FLAGS bit is
    set in the SIPs the daemon commands no motion and logs why. After the release the motors are
    disabled (P2OS §2.1, the emulator does this) and the robot must not move again until an
    operator `ctl resume` (which sends ENABLE 1); then it drives on."""
    world = circle_world(tmp_path, pillar=False)
    sim = start_sim(tmp_path, world, fault="estop-after=4,estop-clear-after=1")
    cleanup.append(sim)
    sock = tmp_path / "ctl.sock"
    daemon = start_daemon(tmp_path, sim.url, world, until_done=False,
                          extra=["--socket", str(sock)])
    cleanup.append(daemon)
    wait_for(lambda: daemon.has_event("e-stop"), 30.0, "the daemon to report the e-stop")
    time.sleep(0.5)  # 5 s simulated: the flag has been set and cleared again
    reply = _request(sock, b'{"cmd": "resume"}')
    assert reply is not None and reply["ok"] is True, reply
    time.sleep(0.5)  # 5 s simulated of driving after the resume
    daemon.stop()
    sim.stop()
    events = record_events(sim.record)
    sips = [e for e in events if is_sip(e)]
    flagged = [e for e in sips if e.packet.estop]
    assert flagged, "the emulator never set the e-stop flag"
    t_on, t_off = flagged[0].t_s, flagged[-1].t_s
    # While the flag is set (from the first flagged SIP's arrival to the last), no motion.
    during = [e for e in events if is_motion(e) and t_on < e.t_s <= t_off]
    assert during == [], during[:3]
    cycles = read_topic(next(daemon.log_dir.glob("*.mcap")), "/pioneer/cycle")
    reasons = {c["stop_reason"] for _t, c in cycles if c["estop"]}
    assert reasons and all(r and "e-stop" in r for r in reasons), reasons
    # No automatic restart: from the release to the operator's ENABLE 1 the robot stood still.
    enable = next(e for e in events if e.kind == "cmd" and e.command == Command.ENABLE
                  and e.arg == 1 and e.t_s > t_off)
    truth = read_truth(sim.truth)
    still = [s for s in truth if t_on + 1.5 <= s["t_s"] <= enable.t_s]
    assert still, "no truth samples between the e-stop and the resume"
    assert max(s["x_mm"] for s in still) - min(s["x_mm"] for s in still) < 1.0
    assert max(s["y_mm"] for s in still) - min(s["y_mm"] for s in still) < 1.0
    # After the resume it drives again.
    later = [s for s in truth if s["t_s"] >= enable.t_s]
    moved_mm = ((later[-1]["x_mm"] - later[0]["x_mm"]) ** 2
                + (later[-1]["y_mm"] - later[0]["y_mm"]) ** 2) ** 0.5
    assert moved_mm > 200.0, moved_mm
    # What the log says while the motors are off after the release (reported, not asserted).
    last_flagged = max(i for i, (_t, c) in enumerate(cycles) if c["estop"])
    modes_off = sorted({f"{c['mode']}/{c['stop_reason']}" for _t, c in cycles[last_flagged + 1:]
                        if not c["motors_enabled"]})
    (tmp_path / "measured-estop.json").write_text(json.dumps({
        "flagged_sips": len(flagged), "flag_sim_s": t_off - t_on,
        "motion_commands_while_flagged": len(during), "stop_reasons": sorted(reasons),
        "still_until_resume_sim_s": enable.t_s - t_off, "moved_after_resume_mm": moved_mm,
        "logged_modes_with_motors_off_after_release": modes_off}))


def test_delayed_sips_the_circle_still_completes(tmp_path: Path, cleanup: list[Any]) -> None:
    """Every SIP is sent 100 ms (simulated, one SIP period) after it was built: the daemon
    controls on data one cycle old, still completes the circle beside the pillar without
    contact, and the delay does not trip the stale-SIP stop: the SIPs keep their 100 ms rhythm.
    A host that stalls the daemon for the stop's 100 ms (a loaded CI machine) trips it, rightly,
    once per stall; a delay that broke the rhythm would trip it every few SIPs."""
    world = circle_world(tmp_path)
    sim = start_sim(tmp_path, world, fault="delay-ms=100")
    cleanup.append(sim)
    daemon = start_daemon(tmp_path, sim.url, world)
    cleanup.append(daemon)
    code = daemon.wait(RUN_TIMEOUT_S)
    sim.stop()
    assert code == 0, daemon.stderr.read_text()[-3000:]
    assert contacts(read_truth(sim.truth)) == []
    quiet_spells = [e for e in daemon.events() if "stop: no fresh SIP" in json.dumps(e)]
    assert len(quiet_spells) <= 2, quiet_spells
    assert len(sessions(record_events(sim.record))) == 1
