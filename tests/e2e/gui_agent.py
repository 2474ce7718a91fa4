"""Runs inside the real Blender GUI (``blender GUI.blend --python gui_agent.py -- DIR``).

A timer that (1) writes DIR/state.json every tick: the sidebar's active tab, running modal
operators, the last finished operator, whether the target cloth has its Mesh Cache modifier, the
frame, the preview; and (2) answers the driver's requests: the driver writes DIR/cmd.json
{"seq": N, "op": NAME, "args": {...}}, the agent runs op NAME (agent_*.py) and writes
DIR/resp.json {"seq": N, "ok": ..., ...}. The driver (gui_session.py) does the clicks and key
presses with xdotool: the agent never presses a button itself. The timer outlives file loads.
"""

import json
import os
import sys
import time
import traceback

import bpy

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))

import agent_background  # noqa: E402
import agent_panel  # noqa: E402
import agent_preview  # noqa: E402
import agent_runs  # noqa: E402
import agent_selected  # noqa: E402
from agent_scene import last_operator, selected, target_modifier, view3d  # noqa: E402

DIR = sys.argv[sys.argv.index("--") + 1]
OPS = {**agent_panel.OPS, **agent_runs.OPS, **agent_preview.OPS, **agent_selected.OPS, **agent_background.OPS}
_last_seq = None
_started = time.time()


def _write(name: str, data: dict) -> None:
    path = os.path.join(DIR, name)
    with open(path + ".tmp", "w") as file:
        json.dump(data, file, indent=1, default=str)
    os.replace(path + ".tmp", path)


def _answer() -> None:
    """Run the driver's request, if there is a new one."""
    global _last_seq
    path = os.path.join(DIR, "cmd.json")
    if not os.path.exists(path):
        return
    with open(path) as file:
        cmd = json.load(file)
    if cmd["seq"] == _last_seq:
        return
    _last_seq = cmd["seq"]
    try:
        response = {"seq": cmd["seq"], "ok": True, **OPS[cmd["op"]](**cmd.get("args", {}))}
    except Exception:  # noqa: BLE001 - the driver reports it
        response = {"seq": cmd["seq"], "ok": False, "error": traceback.format_exc()}
    _write("resp.json", response)


def tick() -> float:
    state = {"t": round(time.time() - _started, 2)}
    try:
        window, area, ui, main = view3d()
        state["category"] = ui.active_panel_category
        state["modal"] = [op.bl_idname for op in getattr(window, "modal_operators", [])]
        state["last_operator"] = last_operator()
        state["has_modifier"] = target_modifier() is not None
        state["frame"] = bpy.context.scene.frame_current
        state["scenes"] = len(bpy.data.scenes)
        state["retarget_enabled"] = bpy.ops.cloth_retarget.retarget.poll()
        state["selected"] = selected()
        state["preview"] = agent_preview.state()
    except Exception:  # noqa: BLE001 - the driver sees it in the state
        state["error"] = traceback.format_exc()
    try:
        _answer()
    except Exception:  # noqa: BLE001
        state["error"] = traceback.format_exc()
    _write("state.json", state)
    return 0.1


os.makedirs(DIR, exist_ok=True)
bpy.app.timers.register(tick, first_interval=0.5, persistent=True)
print(f"gui_agent: watching {DIR}", flush=True)
