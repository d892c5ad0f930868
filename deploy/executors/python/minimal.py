"""The smallest executor: every action of the robots in HBT_ROBOTS takes
HBT_ACTION_SECONDS (default 1) and succeeds. It answers `sync` with the
atoms HBT_PERCEIVE gives its robot (`dog=on(apple, table);arm=...`, none
by default): what a real robot would see when it joins. A starting point
for a new robot: replace the start with a call to the robot's stack.
With HBT_ACTION_SECONDS=0 it is the protocol's floor (`cargo bench -p hbt
--bench net` measures the start -> status round trip with it).
"""
import os
import queue
import time

from hbt_executor import Link, log, open_session

seconds = float(os.environ.get("HBT_ACTION_SECONDS", "1"))
perceives = {}  # robot -> {atom: True}
for item in filter(None, os.environ.get("HBT_PERCEIVE", "").split(";")):
    robot, _, atom = item.partition("=")
    perceives.setdefault(robot.strip(), {})[atom.strip()] = True
session, commands = open_session(), queue.Queue()


def at_once(cmd):
    """Actions of 0 s are answered on Zenoh's thread; the rest waits in the queue."""
    if seconds == 0 and cmd["type"] == "start":
        links[cmd["robot"]].status(cmd["handle"], "success")
    else:
        commands.put(cmd)


links = {r: Link(session, os.environ["HBT_MISSION"], r, at_once) for r in os.environ["HBT_ROBOTS"].split(",")}
running, ended = {}, set()  # robot -> [handle, ends at, next heartbeat]
while len(ended) < len(links):
    try:
        cmd = commands.get(timeout=0.05)
    except queue.Empty:
        cmd = {"type": "none"}
    link = links.get(cmd.get("robot"))
    if cmd["type"] == "start":
        log(link.robot, f"start {cmd['text']}")
        running[link.robot] = [cmd["handle"], time.monotonic() + seconds, 0]
    elif cmd["type"] == "sync":
        link.perceive(perceives.get(link.robot, {}))
    elif cmd["type"] == "halt":
        running.pop(link.robot, None)
    elif cmd["type"] == "end":
        ended.add(link.robot)
    for robot, run in list(running.items()):
        now = time.monotonic()
        if now >= run[1]:
            links[robot].status(run[0], "success")
            del running[robot]
        elif now >= run[2]:
            links[robot].status(run[0], "running")
            run[2] = now + 0.5
session.close()
