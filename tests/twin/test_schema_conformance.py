"""Live and replayed twin messages validate against docs/schema/twin.schema.json.

The live server is `serve --mock`, driven by a twin client (ping, commands, a rejected command,
a trial) and haptic packets; the session it recorded is then played back through
`grasplook.twin.replay` and every message of the replay validated too.
"""

import asyncio
import json

from websockets.asyncio.client import connect
from websockets.exceptions import ConnectionClosedOK

from grasplook.trials.synthetic import write_session
from grasplook.twin.replay import ReplayServer
from tests.e2e.daemon import engage_events_in, start_daemon
from tests.twin.schema_check import assert_valid, schema_errors

COMMANDS = [
    {"type": "ping", "id": "p", "client_t": 1.5},
    {"type": "command", "id": 1, "command": "set_scale", "value": 3},
    {"type": "command", "id": 2, "command": "set_locks", "axes": ["z"]},
    {"type": "command", "id": 3, "command": "trial_start", "participant": "P07", "mode": "VR"},
    {"type": "command", "id": 4, "command": "trial_outcome", "outcome": "fail"},  # rejected: none stopped yet
    {"type": "command", "id": 5, "command": "no_such_command"},
]


async def replay_messages(session, **kwargs) -> list[dict]:
    """Everything a client receives from a replay, with a ping and a command answered on the way."""
    async with ReplayServer(session, port=0, **kwargs) as server:
        async with connect(server.url) as ws:
            try:
                await ws.send(json.dumps({"type": "ping", "id": 9, "client_t": 2.0}))
                await ws.send(json.dumps({"type": "command", "id": 10, "command": "stop"}))
            except ConnectionClosedOK:  # a fast replay behind schedule after a stall is over at once
                pass
            messages = []
            async with asyncio.timeout(30):
                async for raw in ws:
                    messages.append(json.loads(raw))
    return messages


def test_schema_check_rejects_what_the_issue_reported():
    """The checker itself catches a missing field, a null scale and an unknown hello key."""
    assert any("program_ready" in e for e in schema_errors({"type": "state", "robot": {}}))
    assert schema_errors({"type": "hello", "replay": {}})


async def test_live_server_and_its_replay_validate(tmp_path):
    daemon = start_daemon(tmp_path)
    live: list[dict] = []
    replies: set = set()
    engaged_in_trial = asyncio.Event()

    async def read(ws) -> None:
        async for raw in ws:
            m = json.loads(raw)
            live.append(m)
            if m["type"] != "state":
                replies.add(m["id"])
            elif m["teleop"]["engaged"] and m["trial"]["running"]:
                engaged_in_trial.set()

    try:
        async with connect(daemon.twin_url) as ws:
            async with asyncio.timeout(60):
                live.append(json.loads(await ws.recv()))
                while not (m := json.loads(await ws.recv()))["robot"]["program_ready"]:
                    live.append(m)
                reader = asyncio.create_task(read(ws))
                for message in COMMANDS:
                    await ws.send(json.dumps(message))
                haptic = daemon.operator()
                # A host stall can cut a 0.6 s press short before a state shows it, or trip the
                # program's watchdog so that the whole press falls in its re-arming: press again
                # then (bounded), as the operator would; a try with no stall ends the tries.
                for _ in range(6):
                    stalled_s = daemon.host_stall_s()
                    await haptic.release()  # the daemon engages on a press after a release it has seen
                    await haptic.play(lambda u: (0.0, 0.0, -0.02 * u), 0.6)
                    await asyncio.sleep(0.1)  # the states of the press, at 50 Hz, reach the reader
                    if engaged_in_trial.is_set() or (daemon.disengages()[-1:] != ["host_stall"]
                                                     and daemon.host_stall_s() == stalled_s):
                        break
                haptic.close()
                await ws.send(json.dumps({"type": "command", "id": 6, "command": "trial_stop"}))
                while len(replies) < len(COMMANDS) + 1:
                    await asyncio.sleep(0.02)
                reader.cancel()
        assert daemon.terminate() == 0, daemon.log()
    finally:
        if daemon.process.poll() is None:
            daemon.process.kill()
    assert_valid(live)
    assert {m["type"] for m in live} == {"hello", "state", "ack", "error", "pong"}
    states = [m for m in live if m["type"] == "state"]
    assert engaged_in_trial.is_set(), (
        f"no state engaged in the trial; replies {[m for m in live if m['type'] != 'state']}, "
        f"engages {engage_events_in(daemon.log())}, last teleop {states[-1]['teleop']}")

    (session,) = (tmp_path / "sessions").iterdir()
    replayed = await replay_messages(session, speed=50.0)
    assert_valid(replayed)
    states = [m for m in replayed if m["type"] == "state"]
    assert replayed[0]["type"] == "hello" and "replay" in replayed[0]["server"] and len(states) > 20
    assert {m["type"] for m in replayed} == {"hello", "state", "error", "pong"}
    assert any(s["teleop"]["engaged"] and s["teleop"]["scale"] == 3 and s["teleop"]["locks"] == ["z"]
               and s["trial"]["running"] and s["trial"]["participant"] == "P07" for s in states)
    # (a host stall just before the stop may leave the last state or two re-arming the program)
    assert any(s["robot"]["program_ready"] for s in states[-25:]) and not states[-1]["trial"]["running"]


async def test_replayed_synthetic_study_validates(tmp_path):
    """A recording written without a full hello (a synthetic study) still replays valid messages."""
    study = write_session(tmp_path, participants=("P01",), robot_hz=25.0, speed_m_s=0.05)
    replayed = await replay_messages(study.session_dir, speed=5000.0, rate_hz=None)
    assert_valid(replayed)
    assert replayed[0]["robot_model"] == "ur3"
    assert any(m["type"] == "state" and m["trial"]["running"] for m in replayed)
