"""RtdeClient against the mock controller over loopback (ephemeral ports)."""

from __future__ import annotations

import asyncio
import socket
import struct
import time

import pytest

from grasplook.io.errors import (
    RtdeFieldInUseError,
    RtdeFieldNotFoundError,
    RtdeSetupError,
    RtdeStartRefusedError,
)
from grasplook.io.ur import rtde_codec as c
from grasplook.io.ur.rtde_client import RtdeClient, max_frequency_hz
from grasplook.io.ur.rtde_parser import RtdeParser
from grasplook.mocks.ur.controller import MockRobot


@pytest.fixture
async def mock():
    robot = MockRobot("ur3e", rtde_port=0, script_port=0, dashboard_port=0)
    await robot.start()
    yield robot
    await robot.stop()


async def connected(mock, **kwargs) -> RtdeClient:
    client = RtdeClient("127.0.0.1", mock.ports.rtde, **kwargs)
    await client.connect()
    return client


async def test_streams_500_hz_for_3_s_without_gaps_or_duplicates(mock):
    received: list[float] = []
    client = await connected(mock, on_data=lambda recipe, values: received.append(values[0]))
    assert await client.negotiate_protocol() == 2
    version = await client.get_controller_version()
    assert version.major == 5 and max_frequency_hz(version) == 500.0
    recipe = await client.setup_outputs(
        ("timestamp", "actual_q", "actual_qd", "actual_TCP_pose", "target_q", "robot_mode",
         "safety_mode", "runtime_state", "speed_scaling", "output_int_register_0", "joint_mode",
         "actual_digital_input_bits", "elbow_position"), 500.0)
    assert recipe.types[:3] == ("DOUBLE", "VECTOR6D", "VECTOR6D")
    assert recipe.types[-3:] == ("VECTOR6INT32", "UINT64", "VECTOR3D")
    await client.start()
    await asyncio.sleep(3.0)
    client.close()
    assert len(received) >= 1200, f"only {len(received)} packages in 3 s at 500 Hz"
    ticks = [round(t * 500) for t in received]
    steps = {b - a for a, b in zip(ticks, ticks[1:])}
    assert steps == {1}, f"timestamp steps other than one cycle: {sorted(steps)[:10]}"
    assert mock.skipped_cycles == 0


async def test_lower_frequency_and_two_clients_at_once(mock):
    fast, slow = [], []
    a = await connected(mock, on_data=lambda r, v: fast.append(v[0]))
    b = await connected(mock, on_data=lambda r, v: slow.append(v[0]))
    for client, hz in ((a, 500.0), (b, 125.0)):
        await client.negotiate_protocol()
        await client.setup_outputs(("timestamp",), hz)
        await client.start()
    deadline = time.monotonic() + 5.0  # ~0.5 s of streaming; longer where a host stall pauses the mock
    while (len(fast) <= 150 or len(slow) <= 40) and time.monotonic() < deadline:
        await asyncio.sleep(0.05)
    a.close(), b.close()
    assert len(fast) > 150 and len(slow) > 40
    assert {round((y - x) * 500) for x, y in zip(slow, slow[1:])} == {4}
    assert 3.0 < len(fast) / len(slow) < 5.0


async def test_protocol_v1_fallback_streams_at_controller_rate(mock):
    received = []
    client = await connected(mock, on_data=lambda r, v: received.append(v))
    assert await client.negotiate_protocol(max_version=1) == 1
    recipe = await client.setup_outputs(("timestamp", "robot_mode"), None)
    assert recipe.recipe_id is None
    await client.start()
    deadline = time.monotonic() + 5.0  # ~0.1 s of streaming; longer where a host stall pauses the mock
    while len(received) <= 50 and time.monotonic() < deadline:
        await asyncio.sleep(0.05)
    client.close()
    assert len(received) > 50 and received[-1][1] == 7
    # every cycle's package: the controller's timestamps step by its 2 ms (500 Hz)
    assert {round((b[0] - a[0]) * 500) for a, b in zip(received, received[1:])} == {1}


async def test_not_found_output_and_input(mock):
    client = await connected(mock)
    await client.negotiate_protocol()
    with pytest.raises(RtdeFieldNotFoundError, match="actual_banana") as info:
        await client.setup_outputs(("timestamp", "actual_banana"), 125.0)
    assert info.value.fields == ("actual_banana",)
    # an output-only variable is not an input
    with pytest.raises(RtdeFieldNotFoundError, match="actual_q"):
        await client.setup_inputs(("actual_q",))
    client.close()


async def test_in_use_names_the_register_and_the_likely_owner(mock):
    first = await connected(mock)
    second = await connected(mock)
    for client in (first, second):
        await client.negotiate_protocol()
    await first.setup_inputs(("input_int_register_24", "input_double_register_24"))
    with pytest.raises(RtdeFieldInUseError) as info:
        await second.setup_inputs(("input_double_register_25", "input_int_register_24"))
    assert info.value.fields == ("input_int_register_24",)
    assert "fieldbus" in str(info.value) and "URCap" in str(info.value)
    # the same client may use its own inputs in several recipes
    await first.setup_inputs(("input_int_register_24",))
    first.close()
    await asyncio.sleep(0.1)
    recipe = await second.setup_inputs(("input_int_register_24",))
    assert recipe.types == ("INT32",)
    second.close()


async def test_reserved_inputs_as_a_fieldbus_would(mock):
    mock.reserve_inputs([f"input_int_register_{i}" for i in range(24)])
    client = await connected(mock)
    await client.negotiate_protocol()
    with pytest.raises(RtdeFieldInUseError, match="input_int_register_0"):
        await client.setup_inputs(("input_int_register_0",))
    await client.setup_inputs(("input_int_register_24",))
    client.close()


async def test_start_refused_without_outputs_and_frequency_limit(mock):
    client = await connected(mock)
    await client.negotiate_protocol()
    with pytest.raises(RtdeStartRefusedError, match="no output recipe"):
        await client.start()
    texts = []
    client.on_text = texts.append
    with pytest.raises(RtdeSetupError, match="refused output recipe"):
        await client.setup_outputs(("timestamp",), 1000.0)
    assert texts and "1000" in texts[0].message
    client.close()


async def test_cb3_model_runs_at_125_hz():
    robot = MockRobot("ur3", rtde_port=0, script_port=None, dashboard_port=None)
    await robot.start()
    try:
        received = []
        client = RtdeClient("127.0.0.1", robot.ports.rtde, on_data=lambda r, v: received.append(v[0]))
        await client.connect()
        await client.negotiate_protocol()
        version = await client.get_controller_version()
        assert version.major == 3 and max_frequency_hz(version) == 125.0
        with pytest.raises(RtdeSetupError):
            await client.setup_outputs(("timestamp",), 500.0)
        await client.setup_outputs(("timestamp",), 125.0)
        await client.start()
        for _ in range(500):  # 25 samples at 125 Hz take 0.2 s; a host stall can stretch that
            if len(received) >= 25:
                break
            await asyncio.sleep(0.01)
        client.close()
        assert len(received) >= 25, f"{len(received)} samples in 5 s"
        # one package per 8 ms controller cycle, each with its own timestamp (a stall's backlog
        # is caught up, not skipped)
        assert all(round((b - a) * 125, 3) == 1 for a, b in zip(received, received[1:])), received
    finally:
        await robot.stop()


async def test_inputs_written_reach_the_registers_and_text_messages_arrive(mock):
    texts, values = [], []
    client = await connected(mock, on_text=texts.append, on_data=lambda r, v: values.append(v))
    await client.negotiate_protocol()
    await client.setup_outputs(("input_double_register_30", "output_int_register_30"), 500.0)
    recipe = await client.setup_inputs(("input_double_register_30",))
    await client.start()
    client.write(recipe.encode([0.75]))
    mock.send_text_message("hello from the controller")
    await asyncio.sleep(0.1)
    client.close()
    assert mock.arm.input_double[30] == 0.75
    assert values[-1] == (0.75, 0)
    assert [t.message for t in texts] == ["hello from the controller"]


async def test_mock_answers_raw_bytes_like_a_controller(mock):
    """A client written from the guide alone (blocking socket, hand-made bytes)."""
    def talk() -> list:
        with socket.create_connection(("127.0.0.1", mock.ports.rtde), timeout=2) as sock:
            sock.sendall(b"\x00\x05V\x00\x02" + b"\x00\x03v")
            parser = RtdeParser(c.CONTROLLER, 2)
            out: list = []
            while len(out) < 2:
                out += parser.packages(sock.recv(4096))
            sock.sendall(c.encode(c.SetupOutputs(("timestamp", "nope"), 10.0)))
            while len(out) < 3:
                out += parser.packages(sock.recv(4096))
            return out
    out = await asyncio.to_thread(talk)
    assert out[0] == c.ProtocolVersionReply(True)
    assert out[1] == c.ControllerVersion(5, 11, 1, 108318)
    assert out[2] == c.SetupOutputsReply(0, ("DOUBLE", "NOT_FOUND"))


async def test_empty_names_are_not_variables(mock):
    """A trailing comma (as ur_rtde sends its lists) or a doubled one names no variable."""
    def talk() -> list:
        with socket.create_connection(("127.0.0.1", mock.ports.rtde), timeout=2) as sock:
            parser = RtdeParser(c.CONTROLLER, 2)
            sock.sendall(b"\x00\x05V\x00\x02")
            out: list = []
            while len(out) < 1:
                out += parser.packages(sock.recv(4096))
            # SETUP_OUTPUTS: frequency, then "timestamp,actual_q," by hand
            names = b"timestamp,actual_q,"
            sock.sendall(bytes((0, 3 + 8 + len(names))) + b"O" + struct.pack(">d", 125.0) + names)
            while len(out) < 2:
                out += parser.packages(sock.recv(4096))
            names = b"input_int_register_30,,input_double_register_30,"
            sock.sendall(bytes((0, 3 + len(names))) + b"I" + names)
            while len(out) < 3:
                out += parser.packages(sock.recv(4096))
            return out
    out = await asyncio.to_thread(talk)
    assert out[1] == c.SetupOutputsReply(1, ("DOUBLE", "VECTOR6D"))
    assert out[2] == c.SetupInputsReply(1, ("INT32", "DOUBLE"))
