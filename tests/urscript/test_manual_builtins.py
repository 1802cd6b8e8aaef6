"""The manual's further built-ins: one warning per accepted-only name, errors named."""

from __future__ import annotations

import asyncio
import logging
import re
import socket
import threading
from pathlib import Path
from xmlrpc.server import SimpleXMLRPCServer

import pytest

from tests.urscript.test_script_sockets import _exchange
from tools.fakeur.builtins import IMPLEMENTATIONS
from tools.fakeur.builtins.sockets import XmlRpcProxy
from tools.fakeur.errors import ScriptRuntimeError, ValueProblem
from tools.fakeur.interpreter import Interpreter
from tools.fakeur.still_arm import StillArm
from tools.fakeur.values import Pose
from urscript.signatures import BUILTINS


def _run(source: str):
    interpreter = Interpreter.from_source(source, "<test>", StillArm())
    return asyncio.run(interpreter.run())


def test_an_accepted_built_in_warns_once_per_program(caplog):
    source = "def main():\n  zero_ftsensor()\n  zero_ftsensor()\n  protective_stop()\nend\n"
    with caplog.at_level(logging.WARNING, logger="tools.fakeur.builtins"):
        assert _run(source).status == "finished"
    messages = [r.getMessage() for r in caplog.records]
    assert [m.split(":")[0] for m in messages] == ["zero_ftsensor", "protective_stop"]
    assert all("accepted without effect" in m for m in messages)


def test_a_bad_watchdog_action_is_a_script_error_naming_the_value():
    result = _run('def main():\n  rtde_set_watchdog("input_int_register_0", 10, "explode")\nend\n')
    assert result.status == "error"
    assert "rtde_set_watchdog" in result.error.message and "'explode'" in result.error.message


@pytest.mark.parametrize("keyword", ["kill", "join"])
def test_kill_or_join_of_an_int_other_than_zero_stays_an_error(keyword):
    result = _run(f"def main():\n  h = 3\n  {keyword} h\nend\n")
    assert result.status == "error"
    assert f"`{keyword}` needs a thread handle, not int" in result.error.message


def test_a_name_that_is_no_ur_built_in_is_still_refused_at_load_time():
    with pytest.raises(ScriptRuntimeError, match="unknown function `force_mode_please`"):
        Interpreter.from_source("def main():\n  force_mode_please()\nend\n", "<t>", StillArm())


def test_docs_urscript_lists_every_built_in():
    doc = (Path(__file__).resolve().parents[2] / "docs" / "urscript.md").read_text("utf-8")
    listed = set(re.findall(r"`([a-z_0-9]+)`", doc))
    assert sorted(set(BUILTINS) - listed) == []


def test_socket_set_var_and_get_var_speak_urs_lines():
    received = []

    async def handler(reader, writer):
        received.append(await reader.readline())
        received.append(await reader.readline())
        writer.write(b"speed 42\n")
        await writer.drain()
        received.append(await reader.readline())
        writer.write(b"other 7\n")  # the wrong name: UR's reply is "name value"
        await writer.drain()
        await reader.read()

    result, lines = _exchange(
        handler,
        """
socket_open("127.0.0.1", PORT)
socket_set_var("speed", 42)
textmsg(socket_get_var("speed"))
textmsg(socket_get_var("gain"))
socket_close()
""",
    )
    assert result.status == "finished", result.error
    assert received == [b"SET speed 42\n", b"GET speed\n", b"GET gain\n"]
    assert lines == ["42", "0"]


@pytest.fixture
def xmlrpc_server():
    """A stdlib XML-RPC server on a free loopback port, in a thread: its URL."""
    server = SimpleXMLRPCServer(("127.0.0.1", 0), logRequests=False)
    server.register_function(lambda a, b: a + b, "add")
    server.register_function(lambda p: {**p, "z": p["z"] + 0.1}, "lift")

    def fail():
        raise RuntimeError("no gripper")

    server.register_function(fail, "grip")
    thread = threading.Thread(target=server.serve_forever, daemon=True)
    thread.start()
    try:
        yield f"http://127.0.0.1:{server.server_address[1]}/RPC2"
    finally:
        server.shutdown()
        server.server_close()
        thread.join(5)


def test_rpc_factory_proxy_calls_a_real_xmlrpc_server(xmlrpc_server):
    result_lines = []
    interpreter = Interpreter.from_source(
        f'def main():\n  global proxy = rpc_factory("xmlrpc", "{xmlrpc_server}")\nend\n',
        "<t>",
        StillArm(),
        on_textmsg=result_lines.append,
    )
    assert asyncio.run(interpreter.run()).status == "finished"
    proxy = IMPLEMENTATIONS["rpc_factory"](interpreter, None, "xmlrpc", xmlrpc_server)
    assert proxy.call_method("add", [2, 3]) == 5
    lifted = proxy.call_method("lift", [Pose([0.1, 0.2, 0.3, 0.0, 3.14, 0.0])])
    assert type(lifted) is Pose
    assert lifted == pytest.approx([0.1, 0.2, 0.4, 0.0, 3.14, 0.0])
    with pytest.raises(ValueProblem, match="grip: fault .*no gripper"):
        proxy.call_method("grip", [])


def test_a_script_calls_the_xmlrpc_server_through_the_proxy_methods(xmlrpc_server):
    # The member-call syntax (proxy.method(args)) and rpc_factory's proxy together, as a
    # PolyScope program uses them; a fault is a script error naming the method.
    lines = []
    source = (
        "def main():\n"
        f'  proxy = rpc_factory("xmlrpc", "{xmlrpc_server}")\n'
        "  textmsg(proxy.add(2, 3))\n"
        "  p = proxy.lift(p[0.1, 0.2, 0.3, 0, 3.14, 0])\n"
        "  textmsg(p[2])\n"
        "  proxy.grip()\n"
        "end\n"
    )
    interpreter = Interpreter.from_source(source, "<t>", StillArm(), on_textmsg=lines.append)
    result = asyncio.run(interpreter.run())
    assert lines[0] == "5" and float(lines[1]) == pytest.approx(0.4)
    assert result.status == "error" and "no gripper" in result.error.message
    assert result.error.line == 6


def test_an_int_beyond_xmlrpc_limits_is_a_script_error_naming_the_call(xmlrpc_server):
    source = (
        "def main():\n"
        f'  proxy = rpc_factory("xmlrpc", "{xmlrpc_server}")\n'
        "  x = proxy.add(to_num(\"4294967296\"), 1)\n"
        "end\n"
    )
    result = _run(source)
    assert result.status == "error" and result.error.line == 3
    assert "add: XML-RPC" in result.error.message and "XML-RPC limits" in result.error.message


def test_rpc_factory_refuses_other_types_and_urls():
    result = _run('def main():\n  p = rpc_factory("soap", "http://127.0.0.1:1")\nend\n')
    assert result.status == "error" and '"xmlrpc"' in result.error.message
    result = _run('def main():\n  p = rpc_factory("xmlrpc", "127.0.0.1:1")\nend\n')
    assert result.status == "error" and "http(s) URL" in result.error.message


def test_a_proxy_to_a_closed_port_fails_naming_the_url():
    with socket.socket() as probe:
        probe.bind(("127.0.0.1", 0))
        url = f"http://127.0.0.1:{probe.getsockname()[1]}/RPC2"
    with pytest.raises(ValueProblem, match=f"XML-RPC {url} add"):
        XmlRpcProxy(url).call_method("add", [1, 2])


def test_movep_moves_linearly_and_movec_commands_one_arc():
    arm = StillArm()
    start = arm.forward_kin(None, None)
    via = Pose([start[0] + 0.01, *start[1:]])
    to = Pose([start[0], start[1] + 0.01, *start[2:]])
    p_via, p_to = f"p{list(via)}", f"p{list(to)}"
    source = f"def main():\n  movep({p_via}, a=1.0, v=0.1)\n  movec({p_via}, {p_to}, v=0.2)\nend\n"
    interpreter = Interpreter.from_source(source, "<t>", arm)
    assert asyncio.run(interpreter.run()).status == "finished"
    assert [c for c in arm.commands if c[0] != "halt"] == [
        ("movel", via, 1.0, 0.1, 0.0, 0.0),
        ("movec", via, to, 1.2, 0.2, 0.0, 0),
    ]


def test_get_joint_temp_of_a_joint_that_does_not_exist_names_it():
    result = _run("def main():\n  t = get_joint_temp(6)\nend\n")
    assert result.status == "error" and "joint 6 does not exist (0 to 5)" in result.error.message
