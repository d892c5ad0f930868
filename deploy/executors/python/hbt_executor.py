"""hbt's executor protocol, version 1, for Python robots.

An executor is the robot's own software as hbt sees it: the robot's agent
(`hbt agent --adapter exec`) sends it JSON commands on
`hbt/<mission>/robot/<name>/exec/command` and it answers on
`.../exec/report` (schema: ../exec.v1.schema.json):

    agent -> executor   {"v":1,"type":"start","handle":7,"action":"Grab","args":["bottle","human"],"text":"rover.Grab(bottle, human)"}
                        {"v":1,"type":"halt","handle":7}   {"v":1,"type":"sync"}   {"v":1,"type":"end","success":true}
    executor -> agent   {"v":1,"type":"status","handle":7,"state":"running"|"success"|"failure","reason":"..."}
                        {"v":1,"type":"perception","atoms":[{"atom":"holding(rover, bottle)","holds":true}]}

Send what the robot perceives after an action before its `success`, and
`running` at least once a second while it runs (the agent fails an action
its executor says nothing about for --exec-timeout-ms). Only eclipse-zenoh.
"""
import json
import os
import queue
import sys
import threading

import zenoh

VERSION = 1


class Link:
    """One robot's two keys. Its commands arrive on `commands`, a queue of
    dicts (links may share one) that name the robot in "robot"."""

    def __init__(self, session, mission, robot, commands=None):
        """`commands`: a queue to share, or a function to call with each
        command at once (on Zenoh's thread)."""
        self.robot = robot
        base = f"hbt/{mission}/robot/{robot}/exec"
        self.commands = commands if commands is not None else queue.Queue()
        self._pub = session.declare_publisher(f"{base}/report")
        self._sub = session.declare_subscriber(f"{base}/command", self._on_sample)
        # The agent waits for this token before the robot joins the mission.
        self._token = session.liveliness().declare_token(f"hbt/{mission}/alive/robot/{robot}/exec")
        # The mission's clock gone (or our link to it) is the end as well:
        # an `end` the agent sent may be lost with the router.
        self._clock = session.liveliness().declare_subscriber(f"hbt/{mission}/alive/sim", self._on_clock)

    def _on_clock(self, sample):
        if sample.kind == zenoh.SampleKind.DELETE:
            self._on_sample(None, {"v": VERSION, "type": "end", "success": None})

    def _on_sample(self, sample, msg=None):
        try:
            msg = msg or json.loads(sample.payload.to_bytes())
        except ValueError as e:
            log(self.robot, f"a command that is no JSON: {e}")
            return
        if msg.get("v") != VERSION:
            log(self.robot, f"a command of version {msg.get('v')}: this executor speaks v{VERSION}")
            return
        msg["robot"] = self.robot
        self.commands(msg) if callable(self.commands) else self.commands.put(msg)

    def _put(self, msg):
        self._pub.put(json.dumps({"v": VERSION, **msg}))

    def status(self, handle, state, reason=None):
        msg = {"type": "status", "handle": handle, "state": state}
        if reason:
            msg["reason"] = reason
        self._put(msg)

    def perceive(self, atoms):
        """atoms: {"holding(rover, bottle)": True, ...}"""
        self._put({"type": "perception", "atoms": [{"atom": a, "holds": h} for a, h in atoms.items()]})


def log(robot, message):
    """One line of the executor's log, as hbt's own (JSON with --log-format json)."""
    if os.environ.get("HBT_LOG_FORMAT") == "json":
        print(json.dumps({"level": "INFO", "target": "hbt::executor", "role": f"exec:{robot}",
                          "kind": "executor", "message": message}), flush=True)
    else:
        print(f"{robot}: {message}", flush=True)


def open_session():
    """A Zenoh client session to HBT_CONNECT (set by `hbt run --executor`).
    Under `hbt run --secure`: HBT_ZENOH_CONFIG (TLS, the CA to trust),
    HBT_ZENOH_USER and HBT_ZENOH_PASSWORD as well."""
    path = os.environ.get("HBT_ZENOH_CONFIG")
    config = zenoh.Config.from_file(path) if path else zenoh.Config()
    config.insert_json5("mode", '"client"')
    config.insert_json5("connect/endpoints", json.dumps([os.environ.get("HBT_CONNECT", "tcp/127.0.0.1:7447")]))
    config.insert_json5("scouting/multicast/enabled", "false")
    user = os.environ.get("HBT_ZENOH_USER")
    if user:
        config.insert_json5("transport/auth/usrpwd/user", json.dumps(user))
        config.insert_json5("transport/auth/usrpwd/password", json.dumps(os.environ.get("HBT_ZENOH_PASSWORD", "")))
    session = zenoh.open(config)
    if os.environ.get("HBT_STDIN_LIFELINE"):
        # Started by `hbt run`: end with it (its pipe to our stdin closes).
        threading.Thread(target=lambda: (sys.stdin.read(), os._exit(3)), daemon=True).start()
    return session
