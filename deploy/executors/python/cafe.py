"""The café's robots as real ones would be: a world of their own, real time.

Runs the executors of the robots in HBT_ROBOTS (`rover`, `arm` or both) over
one physical café: actions take seconds (x HBT_TIME_SCALE) and vary, fail now
and then (the gripper slips), the human may take the bottle back from the
rover, and each robot perceives only what is where it is (the arm: what it
reaches). `hbt run cafe --executor rover='python3 deploy/executors/python/cafe.py'`.
"""
import os
import random
import time

from hbt_executor import Link, log, open_session

PLACES = ["human", "dock", "entrance", "counter", "counter_spot"]
SECONDS = {"MoveToNoObject": 1.5, "MoveToWithObject": 1.5, "Grab": 1.0, "PutOn": 1.0}
REACH = {"arm": ["counter", "counter_spot"]}


class Cafe:
    def __init__(self, rng):
        self.rng, self.at = rng, {"rover": rng.choice(["dock", "entrance"])}
        self.on, self.holding, self.taken_back = {"bottle": "human"}, {"rover": None, "arm": None}, False

    def seen(self, robot):
        """What `robot` perceives now: itself, and the items where it is (or reaches)."""
        here = REACH.get(robot) or [self.at[robot]]
        atoms = {f"handempty({robot})": self.holding[robot] is None}
        atoms.update({f"holding({robot}, {o})": self.holding[robot] == o for o in self.on})
        if robot in self.at:
            atoms.update({f"at({robot}, {p})": self.at[robot] == p for p in PLACES})
        atoms.update({f"on({o}, {p})": self.on[o] == p for o in self.on for p in here})
        return atoms

    def unmet(self, robot, action, args):
        """Why `action` cannot be done now (None: it can)."""
        if action == "Grab" and (self.holding[robot] or self.on.get(args[0]) != args[1]):
            return f"{args[0]} is not on {args[1]} within reach"
        if action in ("PutOn", "MoveToWithObject") and self.holding[robot] != args[0]:
            return f"{robot} does not hold {args[0]}"
        if action in ("Grab", "PutOn") and args[1] not in (REACH.get(robot) or [self.at[robot]]):
            return f"{args[1]} is out of {robot}'s reach"
        return None if action in SECONDS else f"{action} is not something this robot can do"

    def finish(self, robot, action, args):
        if action.startswith("MoveTo"):
            self.at[robot] = args[-1]
        elif action == "Grab":
            self.holding[robot], self.on[args[0]] = args[0], None
        elif action == "PutOn":
            self.holding[robot], self.on[args[0]] = None, args[1]


def main():
    robots = os.environ["HBT_ROBOTS"].split(",")
    rng = random.Random(int(os.environ.get("HBT_SEED", "0")))
    scale = float(os.environ.get("HBT_TIME_SCALE", "1"))
    slip, take_back = (float(os.environ.get(k, d)) for k, d in (("HBT_SLIP_P", "0.1"), ("HBT_TAKE_BACK_P", "0.5")))
    session, world = open_session(), Cafe(rng)
    links = {r: Link(session, os.environ["HBT_MISSION"], r) for r in robots}
    runs, ended = {}, set()  # robot -> {handle, action, args, ends, beat, taken}
    while len(ended) < len(robots):
        now = time.monotonic()
        for robot, link in links.items():
            while not link.commands.empty():
                cmd = link.commands.get()
                if cmd["type"] == "start":
                    why = world.unmet(robot, cmd["action"], cmd["args"])
                    if why or robot in runs:
                        link.status(cmd["handle"], "failure", why or "busy with another action")
                        continue
                    took = SECONDS[cmd["action"]] * scale * rng.uniform(0.8, 1.5)
                    taken = cmd["action"] == "MoveToWithObject" and not world.taken_back and rng.random() < take_back
                    runs[robot] = dict(cmd, ends=now + took, beat=now, taken=taken and now + took / 2)
                    log(robot, f"start {cmd['text']} ({took:.2f} s)")
                elif cmd["type"] == "halt" and runs.get(robot, {}).get("handle") == cmd["handle"]:
                    del runs[robot]
                elif cmd["type"] == "sync":
                    link.perceive(world.seen(robot))
                elif cmd["type"] == "end":
                    ended.add(robot)
            run = runs.get(robot)
            if run is None:
                continue
            handle, action, args = run["handle"], run["action"], run["args"]
            if run["taken"] and now >= run["taken"]:
                world.taken_back, world.holding[robot], world.on[args[0]] = True, None, "human"
                log(robot, f"the human takes {args[0]} back")
                link.perceive(world.seen(robot))
                link.status(handle, "failure", f"the human took {args[0]} back")
                del runs[robot]
            elif now >= run["ends"]:
                why = world.unmet(robot, action, args)
                why = why or (action in ("Grab", "PutOn") and rng.random() < slip and "the gripper slipped")
                if not why:
                    world.finish(robot, action, args)
                link.perceive(world.seen(robot))
                link.status(handle, "failure" if why else "success", why or None)
                log(robot, f"{run['text']}: {why or 'done'}")
                del runs[robot]
            elif now >= run["beat"]:
                link.status(handle, "running")
                run["beat"] = now + 0.5
        time.sleep(0.005)
    session.close()


if __name__ == "__main__":
    main()
