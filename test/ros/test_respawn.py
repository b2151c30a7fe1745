"""Warm respawn (topo_spn.ros.respawn): the parent's rules with plain child functions, run in
a fresh interpreter each (no torch or DDS threads to fork), and ``spn_inference --respawn``
over real DDS: a node killed with SIGKILL is replaced and answers the latched map again."""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import textwrap
import time
from pathlib import Path

import pytest
from processes import process_group
from ros_client import Client
from test_inference_node import _publish_until_answered, maps, model_path  # noqa: F401 (fixtures)
from topo_spn_msgs.msg import SemanticMap, TopologicalMap

from topo_spn.ros.conversions import topo_map_to_msg
from topo_spn.ros.qos import LATCHED
from topo_spn.ros.respawn import QUICK_DEATHS, RESPAWN_FLAG, child_processes, is_alive, take_flag


def _respawning(tmp_path: Path, child_body: str, quick_death_s: float | None = None) -> tuple[int, list[str], str]:
    """Run ``respawning`` in a fresh interpreter with a child that executes ``child_body``
    (``run``: how many times a child ran before this one; ``runs``: the file counting them).
    Returns the parent's exit code, one line per child run, and what the parent logged."""
    tmp_path.mkdir(exist_ok=True)
    runs = tmp_path / "runs"
    script = textwrap.dedent(f"""
        import os, signal, sys, time
        from pathlib import Path
        from topo_spn.ros import respawn
        if {quick_death_s!r} is not None:
            respawn.QUICK_DEATH_S = {quick_death_s!r}
        runs = Path({str(runs)!r})
        def child():
            run = len(runs.read_text().splitlines()) if runs.exists() else 0
            with runs.open("a") as f:
                f.write(f"{{os.getpid()}}\\n")
        """) + textwrap.indent(textwrap.dedent(child_body), "    ") + textwrap.dedent("""
        sys.exit(respawn.respawning(child, "demo", log=lambda line: print(line, file=sys.stderr, flush=True)))
        """)
    done = subprocess.run([sys.executable, "-c", script], capture_output=True, text=True, timeout=60)
    return done.returncode, runs.read_text().splitlines() if runs.exists() else [], done.stderr


def test_a_child_that_shuts_down_ends_the_parent_with_its_code(tmp_path: Path) -> None:
    code, runs, log = _respawning(tmp_path, "return 0")
    assert (code, len(runs), log) == (0, 1, "")
    code, runs, log = _respawning(tmp_path / "refused", "return 2")  # refused its parameters: no respawn
    assert (code, len(runs), log) == (2, 1, "")


def test_a_killed_child_is_forked_again_and_each_respawn_is_logged(tmp_path: Path) -> None:
    code, runs, log = _respawning(tmp_path, """
        if run < 2:
            os.kill(os.getpid(), signal.SIGKILL)
        return 0
        """)
    assert code == 0 and len(runs) == 3 and len(set(runs)) == 3  # three processes
    assert log.splitlines() == ["demo: the node process was killed by SIGKILL; starting it again"] * 2


def test_a_crash_loop_is_given_up_but_slow_deaths_are_respawned(tmp_path: Path) -> None:
    code, runs, log = _respawning(tmp_path, "raise RuntimeError('broken model')")
    assert code == 1 and len(runs) == QUICK_DEATHS + 1
    assert log.count("RuntimeError: broken model") == QUICK_DEATHS + 1  # each child's traceback
    assert log.splitlines()[-1] == f"demo: the node died {QUICK_DEATHS + 1} times in a row within 2 s of starting; giving up"
    # no death counts as quick: the same child is respawned until it shuts down
    code, runs, _ = _respawning(tmp_path / "slow", "return 1 if run < QUICK + 3 else 0".replace("QUICK", str(QUICK_DEATHS)), quick_death_s=0.0)
    assert code == 0 and len(runs) == QUICK_DEATHS + 4


def test_sigterm_to_the_parent_stops_the_child_and_a_killed_parent_takes_its_child_along() -> None:
    script = textwrap.dedent("""
        import sys, time
        from topo_spn.ros.respawn import respawning
        def child():
            while True:
                time.sleep(1)
        sys.exit(respawning(child, "demo"))
        """)
    for signum in (signal.SIGTERM, signal.SIGKILL):
        parent = subprocess.Popen([sys.executable, "-c", script], stderr=subprocess.PIPE, text=True)
        try:
            (child,) = child_processes(parent.pid)
            os.kill(parent.pid, signum)
            code = parent.wait(timeout=10)
            assert code == (0 if signum == signal.SIGTERM else -signal.SIGKILL)
            deadline = time.monotonic() + 10
            while is_alive(child) and time.monotonic() < deadline:
                time.sleep(0.01)
            assert not is_alive(child), f"the child outlived a parent stopped by {signum.name}"
        finally:
            if parent.poll() is None:
                parent.kill()
            parent.communicate()


@pytest.mark.parametrize(
    ("args", "expected"),
    [
        (["prog"], (False, ["prog"])),
        (["prog", RESPAWN_FLAG], (True, ["prog"])),
        (["prog", RESPAWN_FLAG, "--ros-args", "-p", "a:=1"], (True, ["prog", "--ros-args", "-p", "a:=1"])),
        (["prog", "--ros-args", "-p", RESPAWN_FLAG], (False, ["prog", "--ros-args", "-p", RESPAWN_FLAG])),  # a ROS argument
    ],
)
def test_the_flag_is_the_programs_own_argument(args: list[str], expected: tuple[bool, list[str]]) -> None:
    assert take_flag(args, RESPAWN_FLAG) == expected


def test_a_killed_node_is_respawned_and_answers_the_latched_map_again(ros_env, model_path, maps) -> None:
    """``spn_inference --respawn`` over DDS: the node process killed with SIGKILL is replaced
    by a new one, which answers the map still latched on /topo_map; SIGINT to the parent
    (what Ctrl-C and launch send) ends both."""
    with process_group(ros_env) as group:
        parent = group.start_python(
            "-m", "topo_spn.ros.inference_node", RESPAWN_FLAG, "--ros-args", "-p", f"model_path:={model_path}", "-p", "publish_markers:=false"
        )
        client = Client()
        try:
            answers = client.collect(SemanticMap, "/semantic_map", LATCHED)
            publisher = client.node.create_publisher(TopologicalMap, "/topo_map", LATCHED)
            msg = topo_map_to_msg(maps[1])
            msg.revision = 7
            _publish_until_answered(client, publisher, msg, answers)
            (first,) = child_processes(parent.pid)
            time.sleep(2.5)  # past QUICK_DEATH_S: not a crash loop
            os.kill(first, signal.SIGKILL)
            answered = len(answers)
            client.spin_until(lambda: len(answers) > answered, 60, "the respawned node's answer to the latched map")
            assert answers[-1].map_revision == 7 and len(answers[-1].place_ids) == len(maps[1])
            (second,) = child_processes(parent.pid)
            assert second != first
        finally:
            client.close()
        os.kill(parent.pid, signal.SIGINT)
        _, err = parent.communicate(timeout=20)
    assert parent.returncode == 0, err
    assert "spn_inference: the node process was killed by SIGKILL; starting it again" in err
    assert not is_alive(second)
